//! GIS files through GDAL and OGR: elevation rasters (any format GDAL reads) and
//! polygons or lines (GeoJSON, Shapefile, GeoPackage, ...) in; GeoTIFF out. Everything
//! here works in one projected CRS, the DEM's: a geographic (degrees) raster is refused,
//! and a vector file in another CRS is reprojected into the DEM's (one with no CRS is
//! refused, never guessed).

use gdal::spatial_ref::{AxisMappingStrategy, CoordTransform, SpatialRef};
use gdal::vector::{Geometry, LayerAccess};
use gdal::{Dataset, Metadata};
use std::path::Path;

/// A north-up raster grid: `values[row * width + col]`, row 0 the first row of the
/// file; the affine transform is GDAL's (x = t0 + (col + 1/2) t1 at a cell centre,
/// y = t3 + (row + 1/2) t5), with no rotation terms.
#[derive(Debug, Clone, PartialEq)]
pub struct Grid {
    pub width: usize,
    pub height: usize,
    pub transform: [f64; 6],
    pub values: Vec<f64>,
}

impl Grid {
    /// Centre of cell (col, row) in map coordinates.
    pub fn centre(&self, col: usize, row: usize) -> (f64, f64) {
        let t = &self.transform;
        (t[0] + (col as f64 + 0.5) * t[1], t[3] + (row as f64 + 0.5) * t[5])
    }

    /// Cell area, m^2.
    pub fn cell_area(&self) -> f64 {
        (self.transform[1] * self.transform[5]).abs()
    }

    /// The easting of each column's centre and the northing of each row's centre.
    pub fn axes(&self) -> (Vec<f64>, Vec<f64>) {
        ((0..self.width).map(|c| self.centre(c, 0).0).collect(), (0..self.height).map(|r| self.centre(0, r).1).collect())
    }

    /// The transform of the grid whose cell centres are `xs` and `ys` (evenly spaced,
    /// as [`Grid::axes`] gives them); None when they are not.
    pub fn transform_of(xs: &[f64], ys: &[f64]) -> Option<[f64; 6]> {
        let step = |v: &[f64]| -> Option<f64> {
            if v.len() < 2 {
                return None;
            }
            let d = (v[v.len() - 1] - v[0]) / (v.len() - 1) as f64;
            let even = v.windows(2).all(|w| ((w[1] - w[0]) - d).abs() <= 1e-6 * d.abs());
            (even && d != 0.0).then_some(d)
        };
        let (dx, dy) = (step(xs)?, step(ys)?);
        Some([xs[0] - 0.5 * dx, dx, 0.0, ys[0] - 0.5 * dy, 0.0, dy])
    }
}

/// The CRS of a DEM: its WKT as GDAL writes it, and its EPSG code where it has one.
#[derive(Debug, Clone, PartialEq)]
pub struct Crs {
    pub wkt: String,
    pub epsg: Option<u32>,
    /// A short human name ("WGS 84 / UTM zone 48N").
    pub name: String,
}

impl Crs {
    fn of(srs: &SpatialRef) -> Result<Crs, String> {
        let mut srs = srs.clone();
        let epsg = match srs.auth_code() {
            Ok(c) if c > 0 => Some(c as u32),
            _ => {
                let _ = srs.auto_identify_epsg();
                srs.auth_code().ok().filter(|&c| c > 0).map(|c| c as u32)
            }
        };
        Ok(Crs { wkt: srs.to_wkt().map_err(|e| e.to_string())?, epsg, name: srs.name().unwrap_or_else(|| "unnamed".into()) })
    }

    pub fn spatial_ref(&self) -> Result<SpatialRef, String> {
        let mut srs = SpatialRef::from_wkt(&self.wkt).map_err(|e| format!("the CRS's WKT does not parse: {e}"))?;
        srs.set_axis_mapping_strategy(AxisMappingStrategy::TraditionalGisOrder);
        Ok(srs)
    }
}

/// Map window [xmin, ymin, xmax, ymax] in the DEM's CRS.
pub type Window = [f64; 4];

/// Reads band 1 of a raster as a projected elevation grid. `clip` keeps the cells whose
/// centres lie inside the window. Refused, naming the file: no CRS, a geographic CRS,
/// units other than metres, a rotated grid, nodata (or NaN) cells inside the window.
pub fn read_dem(path: &Path, clip: Option<Window>) -> Result<(Grid, Crs), String> {
    let name = path.display();
    if !path.is_file() {
        return Err(format!("{name}: no such file"));
    }
    let ds = Dataset::open(path).map_err(|e| format!("{name}: GDAL cannot open it as a raster: {e}"))?;
    if ds.raster_count() < 1 {
        return Err(format!("{name}: holds no raster band"));
    }
    let srs = ds
        .spatial_ref()
        .map_err(|_| format!("{name}: the raster has no coordinate reference system; give it one (gdal_edit.py -a_srs EPSG:...)"))?;
    if srs.is_geographic() || srs.is_derived_geographic() {
        return Err(format!(
            "{name}: its CRS ({}) is geographic (degrees); runout needs a projected CRS in metres: reproject it first, e.g. gdalwarp -t_srs EPSG:32648 (WGS 84 / UTM 48N) {name} dem_utm.tif",
            srs.name().unwrap_or_default()
        ));
    }
    if !srs.is_projected() {
        return Err(format!(
            "{name}: its CRS ({}) is not a projected CRS; give it a projected one in metres",
            srs.name().unwrap_or_default()
        ));
    }
    if (srs.linear_units() - 1.0).abs() > 1e-9 {
        return Err(format!(
            "{name}: its CRS's unit is {} ({} m), not the metre; reproject it to a CRS in metres",
            srs.linear_units_name().unwrap_or_default(),
            srs.linear_units()
        ));
    }
    let t = ds.geo_transform().map_err(|e| format!("{name}: no geotransform: {e}"))?;
    if t[2] != 0.0 || t[4] != 0.0 {
        return Err(format!("{name}: the grid is rotated (geotransform {t:?}); warp it north-up first (gdalwarp)"));
    }
    if !(t[1] > 0.0 && t[5] != 0.0) {
        return Err(format!("{name}: cell size {} x {} is not usable", t[1], t[5]));
    }
    let (w, h) = ds.raster_size();
    // The window as a range of whole cells whose centres lie inside it.
    let (c0, c1, r0, r1) = match clip {
        None => (0, w, 0, h),
        Some([xmin, ymin, xmax, ymax]) => {
            let cols: Vec<usize> = (0..w).filter(|&c| (xmin..=xmax).contains(&(t[0] + (c as f64 + 0.5) * t[1]))).collect();
            let rows: Vec<usize> = (0..h).filter(|&r| (ymin..=ymax).contains(&(t[3] + (r as f64 + 0.5) * t[5]))).collect();
            match (cols.first(), cols.last(), rows.first(), rows.last()) {
                (Some(&a), Some(&b), Some(&c), Some(&d)) => (a, b + 1, c, d + 1),
                _ => {
                    let (x1, y1) = (t[0] + w as f64 * t[1], t[3] + h as f64 * t[5]);
                    return Err(format!(
                        "{name}: the clip window [{xmin}, {ymin}, {xmax}, {ymax}] holds no cell centre of the DEM, which spans x {} to {}, y {} to {}",
                        t[0],
                        x1,
                        t[3].min(y1),
                        t[3].max(y1)
                    ));
                }
            }
        }
    };
    let (cw, ch) = (c1 - c0, r1 - r0);
    if cw < 2 || ch < 2 {
        return Err(format!("{name}: the DEM (after the clip window) is {cw} x {ch} cells; at least 2 x 2 are needed"));
    }
    let band = ds.rasterband(1).map_err(|e| format!("{name}: band 1: {e}"))?;
    let buf =
        band.read_as::<f64>((c0 as isize, r0 as isize), (cw, ch), (cw, ch), None).map_err(|e| format!("{name}: reading band 1: {e}"))?;
    let nodata = band.no_data_value();
    let values = buf.data().to_vec();
    if let Some(k) = values.iter().position(|&v| !v.is_finite() || nodata.is_some_and(|nd| v == nd)) {
        let bad = values.iter().filter(|&&v| !v.is_finite() || nodata.is_some_and(|nd| v == nd)).count();
        let (col, row) = (c0 + k % cw, r0 + k / cw);
        return Err(format!(
            "{name}: {bad} cell(s) hold no elevation (nodata), the first at column {col}, row {row} (x {:.2}, y {:.2}); fill them (gdal_fillnodata.py) or clip them off with terrain.clip",
            t[0] + (col as f64 + 0.5) * t[1],
            t[3] + (row as f64 + 0.5) * t[5]
        ));
    }
    let transform = [t[0] + c0 as f64 * t[1], t[1], 0.0, t[3] + r0 as f64 * t[5], 0.0, t[5]];
    Ok((Grid { width: cw, height: ch, transform, values }, Crs::of(&srs)?))
}

/// Reads band 1 of a raster that must share `crs` (a pre-failure surface): the grid may
/// differ from the DEM's.
pub fn read_surface(path: &Path, crs: &Crs) -> Result<Grid, String> {
    let (grid, its) = read_dem(path, None)?;
    let (a, b) = (crs.spatial_ref()?, its.spatial_ref()?);
    if a != b {
        return Err(format!(
            "{}: its CRS ({}) is not the DEM's ({}); reproject it onto the DEM's CRS first (gdalwarp)",
            path.display(),
            its.name,
            crs.name
        ));
    }
    Ok(grid)
}

/// The geometries of every feature of every layer of a vector file, each with the
/// layer's CRS, reprojected into `crs`.
fn read_geometries(path: &Path, crs: &Crs, what: &str) -> Result<Vec<Geometry>, String> {
    let name = path.display();
    if !path.is_file() {
        return Err(format!("{name}: no such file"));
    }
    let ds = Dataset::open(path).map_err(|e| format!("{name}: OGR cannot open it as a vector file: {e}"))?;
    let target = crs.spatial_ref()?;
    let mut out = Vec::new();
    for mut layer in ds.layers() {
        let Some(mut srs) = layer.spatial_ref() else {
            return Err(format!(
                "{name}: layer {:?} has no CRS, so its {what} cannot be placed on the DEM; give the file a CRS (ogr2ogr -a_srs EPSG:...)",
                layer.name()
            ));
        };
        srs.set_axis_mapping_strategy(AxisMappingStrategy::TraditionalGisOrder);
        let transform =
            if srs == target {
                None
            } else {
                Some(CoordTransform::new(&srs, &target).map_err(|e| {
                    format!("{name}: cannot reproject from {} to the DEM's {}: {e}", srs.name().unwrap_or_default(), crs.name)
                })?)
            };
        for feature in layer.features() {
            let Some(g) = feature.geometry() else { continue };
            let g = match &transform {
                Some(t) => g.transform(t).map_err(|e| format!("{name}: reprojecting a {what}: {e}"))?,
                None => g.clone(),
            };
            out.push(g);
        }
    }
    if out.is_empty() {
        return Err(format!("{name}: holds no feature with a geometry"));
    }
    Ok(out)
}

/// The (x, y) points of a ring or line string.
fn ring(g: &Geometry) -> Vec<[f64; 2]> {
    let mut pts = Vec::new();
    g.get_points(&mut pts);
    pts.into_iter().map(|(x, y, _)| [x, y]).collect()
}

/// A polygon: its outer ring and its holes, in the DEM's CRS.
#[derive(Debug, Clone, PartialEq)]
pub struct Polygon {
    pub outer: Vec<[f64; 2]>,
    pub holes: Vec<Vec<[f64; 2]>>,
}

impl Polygon {
    /// Whether (x, y) lies inside the outer ring and in no hole.
    pub fn contains(&self, x: f64, y: f64) -> bool {
        crate::terrain::inside_polygon(&self.outer, x, y) && !self.holes.iter().any(|h| crate::terrain::inside_polygon(h, x, y))
    }

    /// Area, m^2 (shoelace).
    pub fn area(&self) -> f64 {
        let a = |r: &[[f64; 2]]| {
            let n = r.len();
            (0..n).map(|k| r[k][0] * r[(k + 1) % n][1] - r[(k + 1) % n][0] * r[k][1]).sum::<f64>().abs() / 2.0
        };
        a(&self.outer) - self.holes.iter().map(|h| a(h)).sum::<f64>()
    }
}

/// Every polygon (multipolygons split) of a vector file, in the DEM's CRS.
pub fn read_polygons(path: &Path, crs: &Crs) -> Result<Vec<Polygon>, String> {
    use gdal::vector::geometry_type_flatten;
    use gdal::vector::OGRwkbGeometryType::{wkbMultiPolygon, wkbPolygon};
    let mut out = Vec::new();
    for g in read_geometries(path, crs, "release polygon")? {
        let polygon = |p: &Geometry| Polygon {
            outer: ring(&p.get_geometry(0)),
            holes: (1..p.geometry_count()).map(|k| ring(&p.get_geometry(k))).collect(),
        };
        match geometry_type_flatten(g.geometry_type()) {
            t if t == wkbPolygon => out.push(polygon(&g)),
            t if t == wkbMultiPolygon => {
                for k in 0..g.geometry_count() {
                    out.push(polygon(&g.get_geometry(k)));
                }
            }
            _ => return Err(format!("{}: a {} is not a polygon; the release needs polygons", path.display(), g.geometry_name())),
        }
    }
    Ok(out)
}

/// The first line string of a vector file, in the DEM's CRS (a thalweg).
pub fn read_line(path: &Path, crs: &Crs) -> Result<Vec<[f64; 2]>, String> {
    use gdal::vector::geometry_type_flatten;
    use gdal::vector::OGRwkbGeometryType::{wkbLineString, wkbMultiLineString};
    let geoms = read_geometries(path, crs, "line")?;
    let g = &geoms[0];
    let pts = match geometry_type_flatten(g.geometry_type()) {
        t if t == wkbLineString => ring(g),
        t if t == wkbMultiLineString && g.geometry_count() == 1 => ring(&g.get_geometry(0)),
        _ => return Err(format!("{}: its first feature is a {}, not one line string", path.display(), g.geometry_name())),
    };
    if pts.len() < 2 {
        return Err(format!("{}: the line has {} point(s); at least two are needed", path.display(), pts.len()));
    }
    Ok(pts)
}

/// Writes `grid` as a one-band Float64 GeoTIFF at `path` (which must not exist: the
/// caller writes beside the final name and renames), NaN as nodata.
pub fn write_geotiff(path: &Path, grid: &Grid, crs: &Crs, description: &str) -> Result<(), String> {
    let name = path.display();
    let driver = gdal::DriverManager::get_driver_by_name("GTiff").map_err(|e| format!("GDAL has no GTiff driver: {e}"))?;
    let options = gdal::raster::RasterCreationOptions::from_iter(["COMPRESS=DEFLATE", "PREDICTOR=3"]);
    let mut ds = driver
        .create_with_band_type_with_options::<f64, _>(path, grid.width, grid.height, 1, &options)
        .map_err(|e| format!("{name}: cannot create: {e}"))?;
    ds.set_geo_transform(&grid.transform).map_err(|e| format!("{name}: geotransform: {e}"))?;
    ds.set_spatial_ref(&crs.spatial_ref()?).map_err(|e| format!("{name}: CRS: {e}"))?;
    {
        let mut band = ds.rasterband(1).map_err(|e| format!("{name}: band: {e}"))?;
        band.set_no_data_value(Some(f64::NAN)).map_err(|e| format!("{name}: nodata: {e}"))?;
        band.set_description(description).map_err(|e| format!("{name}: description: {e}"))?;
        let mut buf = gdal::raster::Buffer::new((grid.width, grid.height), grid.values.clone());
        band.write((0, 0), (grid.width, grid.height), &mut buf).map_err(|e| format!("{name}: writing: {e}"))?;
    }
    ds.close().map_err(|e| format!("{name}: closing: {e}"))?;
    Ok(())
}
