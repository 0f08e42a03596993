#include <petscksp.h>
#include <petscviewer.h>
