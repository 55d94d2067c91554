//! SI base-unit exponents of the unit strings the models use, in the Modelica/FMI unit syntax
//! (`N.m`, `m/s2`, `kg.m2`, `1/s`, `rad/s`): factors joined by `.`, an optional integer
//! exponent after each symbol, and at most one `/`.

/// Exponents of the SI base units (and `rad`, which FMI 2.0 treats as a base unit).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct BaseUnit {
    pub kg: i32,
    pub m: i32,
    pub s: i32,
    pub a: i32,
    pub k: i32,
    pub mol: i32,
    pub cd: i32,
    pub rad: i32,
}

impl BaseUnit {
    fn add_scaled(&mut self, other: BaseUnit, times: i32) {
        self.kg += times * other.kg;
        self.m += times * other.m;
        self.s += times * other.s;
        self.a += times * other.a;
        self.k += times * other.k;
        self.mol += times * other.mol;
        self.cd += times * other.cd;
        self.rad += times * other.rad;
    }
}

fn symbol(name: &str) -> Option<BaseUnit> {
    let b = BaseUnit::default();
    Some(match name {
        "kg" => BaseUnit { kg: 1, ..b },
        "m" => BaseUnit { m: 1, ..b },
        "s" => BaseUnit { s: 1, ..b },
        "A" => BaseUnit { a: 1, ..b },
        "K" => BaseUnit { k: 1, ..b },
        "mol" => BaseUnit { mol: 1, ..b },
        "cd" => BaseUnit { cd: 1, ..b },
        "rad" => BaseUnit { rad: 1, ..b },
        "Hz" => BaseUnit { s: -1, ..b },
        "N" => BaseUnit {
            kg: 1,
            m: 1,
            s: -2,
            ..b
        },
        "J" => BaseUnit {
            kg: 1,
            m: 2,
            s: -2,
            ..b
        },
        "W" => BaseUnit {
            kg: 1,
            m: 2,
            s: -3,
            ..b
        },
        "V" => BaseUnit {
            kg: 1,
            m: 2,
            s: -3,
            a: -1,
            ..b
        },
        "1" => b,
        _ => return None,
    })
}

fn product(factors: &str) -> Option<BaseUnit> {
    let mut total = BaseUnit::default();
    for factor in factors.split('.') {
        let split = factor
            .find(|c: char| c.is_ascii_digit() || c == '-')
            .filter(|&i| i > 0)
            .unwrap_or(factor.len());
        let (name, exponent) = factor.split_at(split);
        let exponent = if exponent.is_empty() {
            1
        } else {
            exponent.parse().ok()?
        };
        total.add_scaled(symbol(name)?, exponent);
    }
    Some(total)
}

/// The base-unit exponents of `unit`, or `None` if it uses a symbol not known here.
pub fn base_unit_of(unit: &str) -> Option<BaseUnit> {
    let mut parts = unit.split('/');
    let numerator = parts.next()?;
    let mut total = product(numerator)?;
    if let Some(denominator) = parts.next() {
        total.add_scaled(product(denominator)?, -1);
    }
    if parts.next().is_some() {
        return None;
    }
    Some(total)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_common_units() {
        let t = base_unit_of("N.m").unwrap();
        assert_eq!((t.kg, t.m, t.s), (1, 2, -2));
        let acc = base_unit_of("m/s2").unwrap();
        assert_eq!((acc.m, acc.s), (1, -2));
        let inertia = base_unit_of("kg.m2").unwrap();
        assert_eq!((inertia.kg, inertia.m), (1, 2));
        assert_eq!(base_unit_of("1/s").unwrap(), base_unit_of("Hz").unwrap());
        let kt = base_unit_of("N.m/A").unwrap();
        assert_eq!((kt.kg, kt.m, kt.s, kt.a), (1, 2, -2, -1));
        let w = base_unit_of("rad/s").unwrap();
        assert_eq!((w.rad, w.s), (1, -1));
        assert!(base_unit_of("parsec").is_none());
        assert!(base_unit_of("m/s/s").is_none());
    }
}
