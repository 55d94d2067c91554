//! The FMI 3.0 view of a model's variable table: the scalars `name[1]`..`name[n]` of the
//! FMI 2.0 table become one array variable `name` of dimension n, and the independent
//! variable `time`, which FMI 3.0 requires to be declared (section 2.4.7.4: "Exactly one
//! variable of an FMU must be defined as independent"), comes first. The table stays the
//! single source of truth: the arrays are derived from it, in its order, and every get and
//! set of an array element goes through the element's own binding, range and check.

use fmi2::{Binding, Causality, Initial, Variability, Variables};

/// The value reference of `time`.
pub const TIME: u32 = 0;

/// The FMI 3.0 type of a variable.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kind {
    Float64,
    Int32,
    Boolean,
    String,
}

impl Kind {
    pub fn name(self) -> &'static str {
        match self {
            Kind::Float64 => "Float64",
            Kind::Int32 => "Int32",
            Kind::Boolean => "Boolean",
            Kind::String => "String",
        }
    }

    fn of<M>(binding: &Binding<M>) -> Self {
        match binding {
            Binding::Real { .. } => Kind::Float64,
            Binding::Integer(_) => Kind::Int32,
            Binding::Boolean(_) => Kind::Boolean,
            Binding::String(_) => Kind::String,
        }
    }
}

/// One FMI 3.0 variable.
#[derive(Clone, Debug, PartialEq)]
pub struct ArrayVariable {
    pub name: String,
    pub kind: Kind,
    /// The FMI 2.0 value references of its elements, in order; empty for `time`.
    pub elements: Vec<u32>,
    /// `Some(n)` for an array of n elements, `None` for a scalar.
    pub dimension: Option<usize>,
    pub causality: Causality,
    pub variability: Variability,
    pub initial: Option<Initial>,
}

impl ArrayVariable {
    pub fn is_time(&self) -> bool {
        self.elements.is_empty()
    }

    /// How many values a get or set of it moves.
    pub fn len(&self) -> usize {
        self.elements.len().max(1)
    }

    pub fn is_empty(&self) -> bool {
        false
    }
}

/// The FMI 3.0 variables; value reference = index.
#[derive(Clone, Debug, PartialEq)]
pub struct Arrays {
    pub variables: Vec<ArrayVariable>,
    /// For each FMI 2.0 value reference, the FMI 3.0 one of the variable it is part of.
    pub of_element: Vec<u32>,
}

/// `name[k]` as (`name`, k).
fn element(name: &str) -> Option<(&str, usize)> {
    let (base, rest) = name.split_once('[')?;
    let index = rest.strip_suffix(']')?.parse().ok()?;
    Some((base, index))
}

impl Arrays {
    /// Groups the table: the elements of an array may be spread over it (the DOB declares
    /// channel by channel), in the order of their index. Refused, naming the variable: an
    /// element that does not follow the one before it (`x[1]`, `x[2]`, ...), elements of one array that differ
    /// in type, causality, variability or initial (one FMI 3.0 variable has one of each), a
    /// name that is both a scalar and an array, and a variable named `time`.
    pub fn of<M: 'static>(table: &Variables<M>) -> Result<Self, String> {
        let mut variables = vec![ArrayVariable {
            name: "time".into(),
            kind: Kind::Float64,
            elements: Vec::new(),
            dimension: None,
            causality: Causality::Independent,
            variability: Variability::Continuous,
            initial: None,
        }];
        let mut of_element = Vec::with_capacity(table.len());
        let mut by_name = std::collections::HashMap::from([("time".to_string(), 0)]);
        for (vr, v) in table.iter().enumerate() {
            let vr = vr as u32;
            let kind = Kind::of(&v.binding);
            let (base, index) = match element(&v.name) {
                Some((base, index)) => (base, Some(index)),
                None if v.name.contains('[') => {
                    return Err(format!(
                        "'{}': only one-dimensional elements name[k] become arrays",
                        v.name
                    ))
                }
                None => (v.name.as_str(), None),
            };
            let known = by_name.get(base).copied();
            match (index, known) {
                (Some(k), Some(at)) if variables[at].dimension == Some(k - 1) => {
                    let last = &mut variables[at];
                    if (last.kind, last.causality, last.variability, last.initial)
                        != (kind, v.causality, v.variability, v.initial)
                    {
                        return Err(format!(
                            "'{}' differs from '{base}[1]' in type, causality, variability or \
                             initial: one FMI 3.0 array has one of each",
                            v.name
                        ));
                    }
                    last.elements.push(vr);
                    last.dimension = Some(k);
                    of_element.push(at as u32);
                }
                (Some(_), Some(at)) if variables[at].dimension.is_some() => {
                    return Err(format!(
                        "'{}' does not follow '{base}[{}]', the element before it in the table",
                        v.name,
                        variables[at].dimension.unwrap_or(0)
                    ));
                }
                (_, Some(_)) => return Err(format!("'{base}' is declared twice")),
                (Some(k), None) if k != 1 => {
                    return Err(format!(
                        "'{}' comes before '{base}[1]' in the table",
                        v.name
                    ));
                }
                (_, None) => {
                    by_name.insert(base.to_string(), variables.len());
                    of_element.push(variables.len() as u32);
                    variables.push(ArrayVariable {
                        name: base.to_string(),
                        kind,
                        elements: vec![vr],
                        dimension: index.map(|_| 1),
                        causality: v.causality,
                        variability: v.variability,
                        initial: v.initial,
                    });
                }
            }
        }
        Ok(Self {
            variables,
            of_element,
        })
    }

    pub fn get(&self, vr: u32) -> Option<&ArrayVariable> {
        self.variables.get(vr as usize)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use fmi2::Variables;

    struct Data {
        x: [f64; 3],
        k: i32,
    }

    fn table(names: &[&'static str]) -> Variables<Data> {
        let mut t = Variables::default();
        for (i, &n) in names.iter().enumerate() {
            if n.starts_with('k') {
                t.integer(n, |d: &Data| d.k).parameter(|d, v| d.k = v);
            } else {
                t.real(n, move |d: &Data| d.x[i % 3]).output();
            }
        }
        t
    }

    #[test]
    fn elements_become_arrays_after_time() {
        let a = Arrays::of(&table(&["x[1]", "x[2]", "k", "x[3]", "y"])).unwrap();
        let names: Vec<_> = a.variables.iter().map(|v| v.name.as_str()).collect();
        assert_eq!(names, ["time", "x", "k", "y"]);
        assert_eq!(a.variables[1].elements, [0, 1, 3]);
        assert_eq!(a.variables[1].dimension, Some(3));
        assert_eq!(a.variables[2].dimension, None);
        assert_eq!(a.of_element, [1, 1, 2, 1, 3]);
        assert!(a.variables[0].is_time());
        assert_eq!(a.variables[0].causality, Causality::Independent);
    }

    #[test]
    fn tables_that_are_not_arrays_are_refused_by_name() {
        let e = Arrays::of(&table(&["x[1]", "x[3]"])).unwrap_err();
        assert!(e.contains("'x[3]' does not follow 'x[1]'"), "{e}");
        let e = Arrays::of(&table(&["x[1]", "k[2]"])).unwrap_err();
        assert!(e.contains("'k[2]'"), "{e}");
        let e = Arrays::of(&table(&["x[1]", "kx[2]"])).unwrap_err();
        assert!(e.contains("'kx[2]' comes before 'kx[1]'"), "{e}");
        let e = Arrays::of(&table(&["time"])).unwrap_err();
        assert!(e.contains("'time' is declared twice"), "{e}");
        let e = Arrays::of(&table(&["y", "x[1]", "y[1]"])).unwrap_err();
        assert!(e.contains("'y' is declared twice"), "{e}");
        let e = Arrays::of(&table(&["x[1,2]"])).unwrap_err();
        assert!(e.contains("one-dimensional"), "{e}");
    }
}
