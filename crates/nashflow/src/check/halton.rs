//! The Halton sequence: a deterministic low-discrepancy sample of the unit cube [0, 1)^d,
//! coordinate k of point s the radical inverse of s in the k-th prime base. Every coordinate
//! has its own prime, so no two coordinates of a sample repeat each other (as they would if
//! the bases cycled). Written here because it is ten lines and no well-kept crate offers it
//! without a heavy dependency.

/// The first `dims` primes, one base per coordinate.
#[derive(Clone, Debug, PartialEq)]
pub struct Halton {
    bases: Vec<u64>,
}

impl Halton {
    /// A sequence in `dims` dimensions.
    pub fn new(dims: usize) -> Self {
        let mut bases = Vec::with_capacity(dims);
        let mut candidate = 2u64;
        while bases.len() < dims {
            if bases
                .iter()
                .take_while(|&&p| p * p <= candidate)
                .all(|&p| !candidate.is_multiple_of(p))
            {
                bases.push(candidate);
            }
            candidate += 1;
        }
        Halton { bases }
    }

    /// Coordinate `dim` of point `index` (≥ 1), in [0, 1).
    /// # Examples
    ///
    /// ```
    /// use nashflow::check::Halton;
    ///
    /// let h = Halton::new(2); // bases 2 and 3
    /// assert_eq!((h.coordinate(1, 0), h.coordinate(2, 0), h.coordinate(3, 0)), (0.5, 0.25, 0.75));
    /// assert!((h.coordinate(1, 1) - 1.0 / 3.0).abs() < 1e-15);
    /// ```
    pub fn coordinate(&self, index: usize, dim: usize) -> f64 {
        let base = self.bases[dim];
        let (mut f, mut r, mut i) = (1.0, 0.0, index as u64);
        while i > 0 {
            f /= base as f64;
            r += f * (i % base) as f64;
            i /= base;
        }
        r
    }

    /// Point `index` (≥ 1), every coordinate.
    pub fn point(&self, index: usize) -> impl Iterator<Item = f64> + '_ {
        (0..self.bases.len()).map(move |d| self.coordinate(index, d))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// With cycling bases (the old `PRIMES[dim % 16]`), coordinates d and d + 16 of every
    /// point were equal for N·m > 16 (Example 1 has 20): the sample lay on a diagonal.
    #[test]
    fn no_two_coordinates_repeat_each_other() {
        let h = Halton::new(40);
        let points: Vec<Vec<f64>> = (1..=64).map(|s| h.point(s).collect()).collect();
        for a in 0..40 {
            for b in a + 1..40 {
                let equal = points.iter().filter(|p| p[a] == p[b]).count();
                assert!(
                    equal < 4,
                    "coordinates {a} and {b} agree on {equal} of 64 points"
                );
            }
        }
        // the radical inverses themselves: base 2 then 3
        assert_eq!(h.coordinate(1, 0), 0.5);
        assert_eq!(h.coordinate(3, 0), 0.75);
        assert!((h.coordinate(4, 1) - 4.0 / 9.0).abs() < 1e-15);
        assert_eq!(h.bases[16], 59);
    }
}
