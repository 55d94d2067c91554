//! The basis: input scaling, the Legendre part in the smooth inputs, the products of the
//! factor inputs.

use serde::{Deserialize, Serialize};

/// A family of features: every product of one input from each group of `factors`, times
/// every product of Legendre polynomials of the basis's smooth inputs of total degree at
/// most `degree`. Consecutive equal groups are taken as combinations with replacement
/// (x_i x_j with i <= j), so that no product appears twice. No factors: the Legendre part
/// alone.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Term {
    /// Groups of input indices (0-based).
    pub factors: Vec<Vec<usize>>,
    pub degree: usize,
}

/// The inputs' intervals, the smooth inputs, the terms.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Basis {
    /// Each input's interval, mapped onto [-1, 1].
    pub input_low: Vec<f64>,
    pub input_high: Vec<f64>,
    /// The inputs of the Legendre part (0-based indices).
    pub smooth: Vec<usize>,
    pub terms: Vec<Term>,
}

/// Highest Legendre degree a basis may ask for: beyond it the number of features of nine
/// smooth inputs passes ten thousand per product.
pub const MAX_DEGREE: usize = 8;

impl Basis {
    pub fn inputs(&self) -> usize {
        self.input_low.len()
    }

    /// Refuses what no expansion can be made of, naming the field.
    pub fn validate(&self) -> Result<(), String> {
        let n = self.inputs();
        if n == 0 || self.input_high.len() != n {
            return Err(format!(
                "input_low and input_high need one value per input ({} and {})",
                n,
                self.input_high.len()
            ));
        }
        for i in 0..n {
            let (low, high) = (self.input_low[i], self.input_high[i]);
            if !(low.is_finite() && high.is_finite() && low < high) {
                return Err(format!("input {i}: the interval [{low}, {high}] is not a finite interval with low < high"));
            }
        }
        if let Some(&i) = self.smooth.iter().find(|&&i| i >= n) {
            return Err(format!("smooth input {i} is not one of the {n} inputs"));
        }
        let mut sorted = self.smooth.clone();
        sorted.sort_unstable();
        sorted.dedup();
        if sorted.len() != self.smooth.len() {
            return Err("smooth lists an input twice".into());
        }
        if self.terms.is_empty() {
            return Err("no terms".into());
        }
        for (t, term) in self.terms.iter().enumerate() {
            if term.degree > MAX_DEGREE {
                return Err(format!(
                    "terms[{t}].degree {} is above {MAX_DEGREE}",
                    term.degree
                ));
            }
            for group in &term.factors {
                if group.is_empty() {
                    return Err(format!("terms[{t}] has an empty factor group"));
                }
                if let Some(&i) = group.iter().find(|&&i| i >= n) {
                    return Err(format!(
                        "terms[{t}]: factor input {i} is not one of the {n} inputs"
                    ));
                }
            }
        }
        Ok(())
    }

    /// The input mapped onto [-1, 1] over its interval.
    pub(crate) fn scale(&self, input: &[f64], scaled: &mut [f64]) {
        for (i, (x, z)) in input.iter().zip(scaled.iter_mut()).enumerate() {
            let (low, high) = (self.input_low[i], self.input_high[i]);
            *z = (2.0 * x - (low + high)) / (high - low);
        }
    }

    pub(crate) fn expansion(&self) -> Result<Expansion, String> {
        self.validate()?;
        let max_degree = self.terms.iter().map(|t| t.degree).max().unwrap_or(0);
        // The smooth part's multi-indices by total degree, each as (position in `smooth`,
        // power) pairs, so that the first `smooth_up_to[d]` are those of degree <= d.
        let s = self.smooth.len();
        let mut monomials = Vec::new();
        let mut smooth_up_to = Vec::new();
        for degree in 0..=max_degree {
            for combination in combinations_with_replacement(s, degree) {
                let mut powers: Vec<(usize, usize)> = Vec::new();
                for v in combination {
                    match powers.last_mut() {
                        Some((last, power)) if *last == v => *power += 1,
                        _ => powers.push((v, 1)),
                    }
                }
                monomials.push(powers);
            }
            smooth_up_to.push(monomials.len());
        }
        let width = max_degree + 1;
        let mut monomial_factors = Vec::new();
        let mut monomial_ends = Vec::new();
        for powers in &monomials {
            monomial_factors.extend(powers.iter().map(|&(v, power)| v * width + power));
            monomial_ends.push(monomial_factors.len());
        }
        let terms = self
            .terms
            .iter()
            .map(|term| ExpandedTerm {
                product_inputs: factor_products(&term.factors).concat(),
                arity: term.factors.len(),
                smooth_count: smooth_up_to[term.degree],
            })
            .collect();
        Ok(Expansion {
            smooth: self.smooth.clone(),
            max_degree,
            monomial_factors,
            monomial_ends,
            terms,
        })
    }

    /// How many features the basis has.
    pub fn feature_count(&self) -> Result<usize, String> {
        Ok(self.expansion()?.feature_count())
    }
}

/// Every non-decreasing sequence of `length` values below `n`.
fn combinations_with_replacement(n: usize, length: usize) -> Vec<Vec<usize>> {
    let mut out = Vec::new();
    let mut current = Vec::with_capacity(length);
    fn extend(
        n: usize,
        length: usize,
        from: usize,
        current: &mut Vec<usize>,
        out: &mut Vec<Vec<usize>>,
    ) {
        if current.len() == length {
            out.push(current.clone());
            return;
        }
        for v in from..n {
            current.push(v);
            extend(n, length, v, current, out);
            current.pop();
        }
    }
    extend(n, length, 0, &mut current, &mut out);
    out
}

/// The input-index tuples of a term's factor products.
fn factor_products(factors: &[Vec<usize>]) -> Vec<Vec<usize>> {
    let mut out: Vec<Vec<usize>> = vec![Vec::new()];
    for (g, group) in factors.iter().enumerate() {
        // Within a run of equal groups, positions in the group never decrease.
        let repeats_previous = g > 0 && factors[g - 1] == *group;
        let mut next = Vec::new();
        for partial in &out {
            let from = if repeats_previous {
                let last = *partial.last().expect("a previous factor");
                group
                    .iter()
                    .position(|&i| i == last)
                    .expect("the same group")
            } else {
                0
            };
            for &i in &group[from..] {
                let mut p = partial.clone();
                p.push(i);
                next.push(p);
            }
        }
        out = next;
    }
    out
}

/// The enumerated basis: what [`super::Model`] evaluates.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct Expansion {
    smooth: Vec<usize>,
    max_degree: usize,
    /// The smooth part's products of Legendre polynomials, by total degree, flat: each
    /// monomial's factors as indices into the Legendre values (position in `smooth` ×
    /// (max_degree + 1) + power), monomial `m`'s ending at `monomial_ends[m]`. One array
    /// read in order, not an allocation per monomial and a multiplication per index: those
    /// were half of an expansion's time.
    monomial_factors: Vec<usize>,
    monomial_ends: Vec<usize>,
    terms: Vec<ExpandedTerm>,
}

/// A [`Term`] enumerated.
#[derive(Clone, Debug, PartialEq)]
struct ExpandedTerm {
    /// The inputs of each factor product, `arity` of them per product, products in order.
    product_inputs: Vec<usize>,
    arity: usize,
    /// How many smooth monomials multiply each product.
    smooth_count: usize,
}

impl ExpandedTerm {
    /// How many factor products: one, the empty product, for a term without factors.
    fn products(&self) -> usize {
        self.product_inputs
            .len()
            .checked_div(self.arity)
            .unwrap_or(1)
    }
}

impl Expansion {
    pub(crate) fn feature_count(&self) -> usize {
        self.terms
            .iter()
            .map(|t| t.products() * t.smooth_count)
            .sum()
    }

    pub(crate) fn legendre_len(&self) -> usize {
        self.smooth.len() * (self.max_degree + 1)
    }

    pub(crate) fn smooth_len(&self) -> usize {
        self.monomial_ends.len()
    }

    /// The features at the scaled input `z` into `features`; `legendre` and `smooth` are
    /// buffers of [`Self::legendre_len`] and [`Self::smooth_len`].
    pub(crate) fn expand(
        &self,
        z: &[f64],
        legendre: &mut [f64],
        smooth: &mut [f64],
        features: &mut [f64],
    ) {
        let width = self.max_degree + 1;
        for (v, &input) in self.smooth.iter().enumerate() {
            let p = &mut legendre[v * width..(v + 1) * width];
            let x = z[input];
            p[0] = 1.0;
            if width > 1 {
                p[1] = x;
            }
            // Bonnet: (k + 1) P_{k+1} = (2k + 1) x P_k - k P_{k-1}.
            for k in 1..width - 1 {
                p[k + 1] = ((2 * k + 1) as f64 * x * p[k] - k as f64 * p[k - 1]) / (k + 1) as f64;
            }
        }
        let mut begin = 0;
        for (value, &end) in smooth.iter_mut().zip(&self.monomial_ends) {
            *value = self.monomial_factors[begin..end]
                .iter()
                .map(|&at| legendre[at])
                .product();
            begin = end;
        }
        let mut at = 0;
        for term in &self.terms {
            let count = term.smooth_count;
            for p in 0..term.products() {
                let inputs = &term.product_inputs[p * term.arity..(p + 1) * term.arity];
                let factor: f64 = inputs.iter().map(|&i| z[i]).product();
                for (f, s) in features[at..at + count].iter_mut().zip(&smooth[..count]) {
                    *f = factor * s;
                }
                at += count;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn basis(terms: Vec<Term>) -> Basis {
        Basis {
            input_low: vec![-1.0; 4],
            input_high: vec![1.0; 4],
            smooth: vec![0, 1],
            terms,
        }
    }

    #[test]
    fn the_feature_count_is_the_products_times_the_smooth_monomials() {
        // Two smooth inputs: 1, 3, 6, 10 monomials up to degree 0, 1, 2, 3.
        let b = basis(vec![
            Term {
                factors: vec![],
                degree: 3,
            },
            Term {
                factors: vec![vec![2, 3]],
                degree: 1,
            },
            Term {
                factors: vec![vec![2, 3], vec![2, 3]],
                degree: 2,
            },
            Term {
                factors: vec![vec![2], vec![3]],
                degree: 0,
            },
        ]);
        // 10 + 2 x 3 + 3 x 6 (x2^2, x2 x3, x3^2) + 1 x 1
        assert_eq!(b.feature_count().unwrap(), 10 + 6 + 18 + 1);
    }

    #[test]
    fn the_smooth_part_is_the_legendre_polynomials() {
        let b = basis(vec![Term {
            factors: vec![],
            degree: 4,
        }]);
        let e = b.expansion().unwrap();
        let mut features = vec![0.0; e.feature_count()];
        let (mut legendre, mut smooth) = (vec![0.0; e.legendre_len()], vec![0.0; e.smooth_len()]);
        let x = 0.3;
        e.expand(
            &[x, 0.0, 0.0, 0.0],
            &mut legendre,
            &mut smooth,
            &mut features,
        );
        // P_4(x) = (35 x^4 - 30 x^2 + 3) / 8, the monomial of input 0 alone at degree 4.
        let p4 = (35.0 * x.powi(4) - 30.0 * x * x + 3.0) / 8.0;
        // Its one factor is P_4 of smooth input 0: Legendre value 0 x (4 + 1) + 4.
        let mut begin = 0;
        let index = e
            .monomial_ends
            .iter()
            .position(|&end| {
                let alone = e.monomial_factors[begin..end] == [4];
                begin = end;
                alone
            })
            .unwrap();
        assert!((features[index] - p4).abs() < 1e-15);
    }

    #[test]
    fn a_basis_with_a_bad_interval_or_index_is_refused_naming_it() {
        let mut b = basis(vec![Term {
            factors: vec![],
            degree: 1,
        }]);
        b.input_high[2] = -1.0;
        assert!(b.validate().unwrap_err().contains("input 2"));
        let b = basis(vec![Term {
            factors: vec![vec![7]],
            degree: 1,
        }]);
        assert!(b.validate().unwrap_err().contains("factor input 7"));
    }
}
