//! Scoring a probability map against an observed footprint, as r.avaflow scores its
//! impact indicator index: each cell is predicted "hit" when its probability reaches a
//! level, and the levels from above 1 down to 0 trace the ROC curve (true-positive
//! rate against false-positive rate over the grid's cells); AUROC is the area under
//! it, by trapezoids (0.5: no skill; 1: every observed cell ranked above every other).

/// The ROC curve of `probability` against `observed` (cell by cell).
#[derive(Debug, Clone, PartialEq)]
pub struct Roc {
    /// Probability level of each point, from above 1 (nothing predicted) down to 0.
    pub levels: Vec<f64>,
    pub false_positive_rate: Vec<f64>,
    pub true_positive_rate: Vec<f64>,
    pub auroc: f64,
    pub observed_cells: usize,
}

/// None when the footprint holds no cell of the grid, or every cell.
pub fn roc(probability: &[f64], observed: &[bool]) -> Option<Roc> {
    let positives = observed.iter().filter(|&&o| o).count();
    let negatives = observed.len() - positives;
    if positives == 0 || negatives == 0 {
        return None;
    }
    let mut cells: Vec<(f64, bool)> = probability.iter().copied().zip(observed.iter().copied()).collect();
    cells.sort_by(|a, b| b.0.total_cmp(&a.0));
    let (mut levels, mut fpr, mut tpr) = (vec![f64::INFINITY], vec![0.0], vec![0.0]);
    let (mut tp, mut fp) = (0usize, 0usize);
    let mut k = 0;
    while k < cells.len() {
        // Every cell at this level is predicted at once (ties make one step).
        let level = cells[k].0;
        while k < cells.len() && cells[k].0 == level {
            if cells[k].1 {
                tp += 1;
            } else {
                fp += 1;
            }
            k += 1;
        }
        levels.push(level);
        fpr.push(fp as f64 / negatives as f64);
        tpr.push(tp as f64 / positives as f64);
    }
    let auroc = fpr.windows(2).zip(tpr.windows(2)).map(|(f, t)| (f[1] - f[0]) * 0.5 * (t[0] + t[1])).sum();
    Some(Roc { levels, false_positive_rate: fpr, true_positive_rate: tpr, auroc, observed_cells: positives })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn perfect_random_and_inverted_scores() {
        let observed = [true, true, false, false];
        assert_eq!(roc(&[1.0, 0.8, 0.2, 0.0], &observed).unwrap().auroc, 1.0);
        assert_eq!(roc(&[0.0, 0.2, 0.8, 1.0], &observed).unwrap().auroc, 0.0);
        // Every cell at one level: the diagonal.
        assert_eq!(roc(&[0.5; 4], &observed).unwrap().auroc, 0.5);
        // One observed cell ranked below one unobserved: 3 of the 4 pairs in order.
        let r = roc(&[0.9, 0.4, 0.6, 0.1], &observed).unwrap();
        assert_eq!(r.auroc, 0.75);
        assert_eq!(r.false_positive_rate.last(), Some(&1.0));
        assert_eq!(r.true_positive_rate.last(), Some(&1.0));
        assert!(roc(&[0.5, 0.5], &[true, true]).is_none());
    }
}
