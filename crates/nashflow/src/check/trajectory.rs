//! Assumption 2 (`ass.non`) confronted with a run. Constants that hold only in a region
//! (every |x^(l)| component, l = 1..n−1, at most the region: the drift's arguments whose
//! constants grow with it, such as the vehicles' drag) say nothing about a run that leaves it:
//! the verdict then becomes unknown with the level and size reached; a run that stays inside
//! confirms the region. Global constants are left as they are.

use super::{CheckId, Evidence, Report, Verdict};

impl Report {
    /// Folds a run's extent into the report: `reached[l]` is the largest |x^(l)| component the
    /// run reached, l = 0..n−1 (see `StateLayout::fold_plant_extent`).
    pub fn confront_run(&mut self, reached: Vec<f64>) {
        let item = self
            .verdicts
            .iter_mut()
            .find(|i| i.id == CheckId::DriftLipschitz);
        if let Some(item) = item
            && let Evidence::Lipschitz(bound) = &item.evidence
            && let Some(region) = bound.region
        {
            let (level, worst) =
                reached
                    .iter()
                    .copied()
                    .enumerate()
                    .skip(1)
                    .fold(
                        (0, 0.0),
                        |best, (l, v)| if v > best.1 { (l, v) } else { best },
                    );
            if worst > region {
                item.verdict = Verdict::unknown(format!(
                    "the constants hold where every |x^(l)| component (l = 1..n−1) is at most {region}, but the run reaches |x^({level})| = {worst:.4}: rerun check with --region {} (the constants grow with it)",
                    worst.ceil()
                ));
            } else {
                item.evidence = Evidence::LipschitzOnRun {
                    bound: bound.clone(),
                    reached: worst,
                };
            }
        }
        self.run_extent = Some(reached);
    }
}
