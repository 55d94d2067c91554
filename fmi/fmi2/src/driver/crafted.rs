//! Crafted FMU states: a serialized state with numbers, lengths, flags or options changed
//! where a generic walk of its fields finds them, encoded again with a valid checksum. The
//! property every model must have: such a state is refused (and the instance keeps the
//! state it had), or it continues with finite outputs.

use super::Driver;
use crate::model::Model;
use serde_value::Value;

/// One change to a state, at the `index`-th place of its kind (counted modulo the number of
/// such places, in a pre-order walk of the fields).
#[derive(Clone, Debug)]
pub enum Mutation {
    /// A number becomes `value`.
    Number { index: usize, value: f64 },
    /// A number is multiplied by `factor`.
    Scale { index: usize, factor: f64 },
    /// A sequence gets `delta` elements more (copies of its last) or fewer.
    Length { index: usize, delta: i8 },
    /// A Boolean is flipped.
    Flip { index: usize },
    /// An integer becomes `value` (wrapped to its type).
    Integer { index: usize, value: i64 },
    /// A present option becomes absent.
    Drop { index: usize },
}

fn visit(value: &mut Value, f: &mut dyn FnMut(&mut Value)) {
    f(value);
    match value {
        Value::Seq(items) => items.iter_mut().for_each(|v| visit(v, f)),
        Value::Map(entries) => entries.values_mut().for_each(|v| visit(v, f)),
        Value::Option(Some(inner)) | Value::Newtype(inner) => visit(inner, f),
        _ => {}
    }
}

/// Applies `change` to the `index`-th (modulo their count) node for which `applies` holds;
/// nothing if there is none.
fn at(
    tree: &mut Value,
    index: usize,
    applies: fn(&Value) -> bool,
    change: &mut dyn FnMut(&mut Value),
) {
    let mut count = 0;
    visit(tree, &mut |v| count += usize::from(applies(v)));
    if count == 0 {
        return;
    }
    let target = index % count;
    let mut seen = 0;
    let mut done = false;
    visit(tree, &mut |v| {
        if !done && applies(v) {
            if seen == target {
                change(v);
                done = true;
            }
            seen += 1;
        }
    });
}

fn is_number(v: &Value) -> bool {
    matches!(v, Value::F64(_) | Value::F32(_))
}

fn is_integer(v: &Value) -> bool {
    matches!(
        v,
        Value::U8(_)
            | Value::U16(_)
            | Value::U32(_)
            | Value::U64(_)
            | Value::I8(_)
            | Value::I16(_)
            | Value::I32(_)
            | Value::I64(_)
    )
}

impl Mutation {
    pub fn apply(&self, tree: &mut Value) {
        match *self {
            Mutation::Number { index, value } => at(tree, index, is_number, &mut |v| {
                *v = Value::F64(value);
            }),
            Mutation::Scale { index, factor } => at(tree, index, is_number, &mut |v| {
                if let Value::F64(x) = v {
                    *x *= factor;
                }
            }),
            Mutation::Length { index, delta } => at(
                tree,
                index,
                |v| matches!(v, Value::Seq(s) if !s.is_empty()),
                &mut |v| {
                    if let Value::Seq(items) = v {
                        let len = items.len() as i64 + i64::from(delta);
                        let last = items.last().cloned().expect("not empty");
                        items.resize(len.max(0) as usize, last);
                    }
                },
            ),
            Mutation::Flip { index } => {
                at(tree, index, |v| matches!(v, Value::Bool(_)), &mut |v| {
                    if let Value::Bool(b) = v {
                        *b = !*b;
                    }
                })
            }
            Mutation::Integer { index, value } => at(tree, index, is_integer, &mut |v| {
                // Wrapping to the field's own type is the point: any bit pattern it can hold.
                *v = match v {
                    Value::U8(_) => Value::U8(value as u8),
                    Value::U16(_) => Value::U16(value as u16),
                    Value::U32(_) => Value::U32(value as u32),
                    Value::U64(_) => Value::U64(value as u64),
                    Value::I8(_) => Value::I8(value as i8),
                    Value::I16(_) => Value::I16(value as i16),
                    Value::I32(_) => Value::I32(value as i32),
                    _ => Value::I64(value),
                };
            }),
            Mutation::Drop { index } => at(
                tree,
                index,
                |v| matches!(v, Value::Option(Some(_))),
                &mut |v| *v = Value::Option(None),
            ),
        }
    }
}

/// What became of a crafted state.
#[derive(Debug)]
pub enum Fate {
    /// The changes make no value of the model's type (bytes the decoder refuses).
    NotAState,
    /// Refused on restore, with this message; the instance kept its state.
    Refused(String),
    /// Restored; `steps` steps completed with finite outputs, then the step that was
    /// refused with `stopped`, if one was.
    Continued {
        steps: usize,
        stopped: Option<String>,
    },
}

impl<M: Model> Driver<M> {
    /// Crafts `base` (a serialized state of this model) with `mutations`, restores it and,
    /// if restored, takes up to `steps` steps of `step` s. An `Err` is a broken property: a
    /// refused restore that changed the instance, or a step that returned OK with a
    /// non-finite output. `base` is restored again at the end.
    pub fn try_crafted(
        &mut self,
        base: &[u8],
        mutations: &[Mutation],
        steps: usize,
        step: f64,
    ) -> Result<Fate, String> {
        let crafted = self.craft(base, |tree| {
            for m in mutations {
                m.apply(tree);
            }
        })?;
        let Some(crafted) = crafted else {
            return Ok(Fate::NotAState);
        };
        let before = self.save()?;
        if let Err(why) = self.load(&crafted) {
            if self.save()? != before {
                return Err(format!("a refused state changed the instance: {why}"));
            }
            return Ok(Fate::Refused(why));
        }
        let mut fate = Fate::Continued {
            steps: 0,
            stopped: None,
        };
        for n in 0..steps {
            let time = self.instance.time();
            if let Err(why) = self.step(time, step) {
                fate = Fate::Continued {
                    steps: n,
                    stopped: Some(why),
                };
                break;
            }
            if let Some((name, value)) = self
                .real_outputs()?
                .into_iter()
                .find(|(_, v)| !v.is_finite())
            {
                return Err(format!(
                    "step {n} from {time} returned OK with {name} = {value}"
                ));
            }
            fate = Fate::Continued {
                steps: n + 1,
                stopped: None,
            };
        }
        self.load(base)
            .map_err(|e| format!("the base state no longer restores: {e}"))?;
        Ok(fate)
    }
}

/// An edit of a state's tree, for tables of crafted cases.
pub type Edit = Box<dyn FnOnce(&mut Value)>;

/// The node at `path` (struct fields by name, sequence elements by index, through options)
/// of the tree of a state, as [`Driver::craft`] gives it to its edit.
pub fn field_mut<'a>(tree: &'a mut Value, path: &[&str]) -> &'a mut Value {
    path.iter().fold(tree, |node, key| {
        let node = match node {
            Value::Option(Some(inner)) | Value::Newtype(inner) => inner.as_mut(),
            other => other,
        };
        match node {
            Value::Map(m) => m
                .get_mut(&Value::String(key.to_string()))
                .unwrap_or_else(|| panic!("no field '{key}'")),
            Value::Seq(s) => &mut s[key.parse::<usize>().expect("an index")],
            other => panic!("'{key}' of {other:?}"),
        }
    })
}

impl<M: Model> Driver<M> {
    /// The message with which the state `base` edited by `edit` is refused; a panic if it
    /// is restored, if it is no state of the model at all, or if the refusal changed the
    /// instance. For the tests of the models' checks.
    pub fn refusal_of(&mut self, base: &[u8], edit: impl FnOnce(&mut Value)) -> String {
        let crafted = self
            .craft(base, edit)
            .expect("a state of the model")
            .expect("a value of the model's type");
        let before = self.save().expect("a state");
        let why = self
            .load(&crafted)
            .expect_err("the crafted state was restored");
        assert!(
            self.save().expect("a state") == before,
            "the refusal changed the instance"
        );
        why
    }
}

#[cfg(feature = "proptest")]
pub mod strategy {
    //! The proptest strategy of [`Mutation`]s: numbers drawn from the values that break
    //! arithmetic (NaN, infinities, the largest and smallest doubles, zero) and from
    //! plausible magnitudes of either sign.

    use super::Mutation;
    use proptest::prelude::*;

    fn number() -> impl Strategy<Value = f64> {
        prop_oneof![
            Just(f64::NAN),
            Just(f64::INFINITY),
            Just(f64::NEG_INFINITY),
            Just(f64::MAX),
            Just(-f64::MAX),
            Just(f64::MIN_POSITIVE),
            Just(0.0),
            -1e6..1e6f64,
            any::<f64>(),
        ]
    }

    fn factor() -> impl Strategy<Value = f64> {
        prop_oneof![
            Just(-1.0),
            Just(2.0),
            Just(1e3),
            Just(1e-3),
            Just(1e12),
            -10.0..10.0f64
        ]
    }

    pub fn mutation() -> impl Strategy<Value = Mutation> {
        let index = any::<usize>();
        prop_oneof![
            4 => (index, number()).prop_map(|(index, value)| Mutation::Number { index, value }),
            3 => (index, factor()).prop_map(|(index, factor)| Mutation::Scale { index, factor }),
            1 => (index, prop_oneof![-3..=-1i8, 1..=3i8])
                .prop_map(|(index, delta)| Mutation::Length { index, delta }),
            1 => index.prop_map(|index| Mutation::Flip { index }),
            1 => (index, prop_oneof![Just(0i64), Just(-1), Just(i64::MAX), -5..100i64])
                .prop_map(|(index, value)| Mutation::Integer { index, value }),
            1 => index.prop_map(|index| Mutation::Drop { index }),
        ]
    }

    /// One to `most` mutations.
    pub fn mutations(most: usize) -> impl Strategy<Value = Vec<Mutation>> {
        proptest::collection::vec(mutation(), 1..=most)
    }

    /// The property for one case: `base` crafted with `mutations` is refused with a
    /// message, or continues for `steps` steps of `step` s with finite outputs.
    pub fn check<M: crate::Model>(
        driver: &mut crate::Driver<M>,
        base: &[u8],
        mutations: &[Mutation],
        steps: usize,
        step: f64,
    ) -> Result<(), TestCaseError> {
        let fate = driver
            .try_crafted(base, mutations, steps, step)
            .map_err(TestCaseError::fail)?;
        if let super::Fate::Refused(why) = fate {
            prop_assert!(!why.is_empty(), "refused without a message");
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::BTreeMap;

    fn tree() -> Value {
        let mut m = BTreeMap::new();
        m.insert(
            Value::String("a".into()),
            Value::Seq(vec![Value::F64(1.0), Value::F64(2.0)]),
        );
        m.insert(Value::String("b".into()), Value::Bool(false));
        m.insert(
            Value::String("c".into()),
            Value::Option(Some(Box::new(Value::U64(7)))),
        );
        Value::Map(m)
    }

    fn field<'a>(t: &'a Value, name: &str) -> &'a Value {
        let Value::Map(m) = t else { panic!() };
        &m[&Value::String(name.into())]
    }

    #[test]
    fn each_mutation_changes_the_place_it_names() {
        let mut t = tree();
        Mutation::Number {
            index: 3,
            value: -5.0,
        }
        .apply(&mut t);
        assert_eq!(
            field(&t, "a"),
            &Value::Seq(vec![Value::F64(1.0), Value::F64(-5.0)])
        );
        Mutation::Scale {
            index: 0,
            factor: 3.0,
        }
        .apply(&mut t);
        Mutation::Length { index: 0, delta: 2 }.apply(&mut t);
        assert_eq!(
            field(&t, "a"),
            &Value::Seq(vec![
                Value::F64(3.0),
                Value::F64(-5.0),
                Value::F64(-5.0),
                Value::F64(-5.0)
            ])
        );
        Mutation::Flip { index: 0 }.apply(&mut t);
        assert_eq!(field(&t, "b"), &Value::Bool(true));
        Mutation::Integer {
            index: 0,
            value: -1,
        }
        .apply(&mut t);
        assert_eq!(
            field(&t, "c"),
            &Value::Option(Some(Box::new(Value::U64(u64::MAX))))
        );
        Mutation::Drop { index: 0 }.apply(&mut t);
        assert_eq!(field(&t, "c"), &Value::Option(None));
    }
}
