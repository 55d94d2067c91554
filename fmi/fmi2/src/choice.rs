//! A String parameter with an Integer twin, for masters that set no String start values.
//!
//! OMSimulator 3.0 applies Real, Integer and Boolean start values from an SSP parameter
//! set but never String ones, so a String selector such as `arm` keeps the FMU's default
//! there. [`Variables::choice`] declares the String parameter (say `arm`) together with an
//! Integer parameter (`arm_code`) that selects one of a fixed list of values by number:
//! 0 leaves the decision to the String, k >= 1 selects the k-th value of the list.
//! (An FMI 2.0 Enumeration would be the natural type, but libcosim 0.0.6 aborts on those.)
//!
//! The rule when both are given: an Integer other than 0 wins over the String's start
//! value, and a String that was set explicitly must name the same value; a contradiction is
//! an error at initialisation that names both parameters ([`Choice::value`]). Nothing is
//! picked silently.

use crate::variables::{VariableBuilder, Variables};
use serde::{Deserialize, Serialize};

/// The names and the numbered values of one choice.
#[derive(Debug)]
pub struct ChoiceSpec {
    /// The String parameter, e.g. `arm`.
    pub name: &'static str,
    /// Its Integer twin, e.g. `arm_code`.
    pub code_name: &'static str,
    /// The values the Integer selects: code k >= 1 is `options[k - 1]`.
    pub options: &'static [&'static str],
}

impl ChoiceSpec {
    /// The code that selects `value`, if it is one of the options.
    pub fn code_of(&self, value: &str) -> Option<i32> {
        self.options
            .iter()
            .position(|o| *o == value)
            .map(|i| i as i32 + 1)
    }

    /// The option that `code` selects (`None` for 0, which leaves the choice to the String,
    /// and for codes outside the list).
    pub fn option(&self, code: i32) -> Option<&'static str> {
        usize::try_from(code)
            .ok()
            .and_then(|k| k.checked_sub(1))
            .and_then(|k| self.options.get(k).copied())
    }

    fn code_list(&self) -> String {
        self.options
            .iter()
            .enumerate()
            .map(|(i, o)| format!("{} = {o}", i + 1))
            .collect::<Vec<_>>()
            .join(", ")
    }

    /// The Integer parameter's description: what each code means and the rule.
    pub fn code_description(&self) -> String {
        format!(
            "Integer form of the String parameter '{name}', for masters that apply no String start values (OMSimulator): 0 = '{name}' decides, {codes}. A code other than 0 selects that value; if '{name}' is set too, both must name the same value (otherwise initialisation fails naming both)",
            name = self.name,
            codes = self.code_list()
        )
    }
}

/// The state of one choice in a model: the String as set, whether it was set, the code.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Choice {
    text: String,
    /// Set through `fmi2SetString` (not the start value any more).
    text_set: bool,
    code: i32,
}

impl Choice {
    /// A choice whose String starts at `default` and whose code starts at 0.
    pub fn new(default: &str) -> Self {
        Self {
            text: default.to_string(),
            text_set: false,
            code: 0,
        }
    }

    /// `fmi2SetString` of the String parameter.
    pub fn set_text(&mut self, text: String) {
        self.text = text;
        self.text_set = true;
    }

    /// `fmi2SetInteger` of the Integer twin.
    pub fn set_code(&mut self, code: i32) {
        self.code = code;
    }

    pub fn code(&self) -> i32 {
        self.code
    }

    /// The value in effect, or an error naming both parameters when they contradict each
    /// other (or the code is not one of the list, which the declared range prevents).
    pub fn value(&self, spec: &ChoiceSpec) -> Result<String, String> {
        if self.code == 0 {
            return Ok(self.text.clone());
        }
        let selected = spec.option(self.code).ok_or_else(|| {
            format!(
                "parameter '{}' = {} is not one of: 0 (use '{}'), {}",
                spec.code_name,
                self.code,
                spec.name,
                spec.code_list()
            )
        })?;
        if self.text_set && self.text != selected {
            return Err(format!(
                "parameters '{name}' = '{text}' and '{code_name}' = {code} ({selected}) contradict each other: set only one of them, or both to the same value",
                name = spec.name,
                text = self.text,
                code_name = spec.code_name,
                code = self.code,
            ));
        }
        Ok(selected.to_string())
    }

    /// What `fmi2GetString` shows: the value in effect, or the String as set while the two
    /// contradict each other (initialisation reports that).
    pub fn shown(&self, spec: &ChoiceSpec) -> String {
        self.value(spec).unwrap_or_else(|_| self.text.clone())
    }
}

impl<M: 'static> Variables<M> {
    /// Declares the String parameter `spec.name` and its Integer twin `spec.code_name`
    /// (a fixed parameter with range 0..=options, described by [`ChoiceSpec::code_description`]),
    /// both bound to the [`Choice`] that `field` and `field_mut` reach. Returns the String's
    /// builder, for its description and check.
    pub fn choice(
        &mut self,
        spec: &'static ChoiceSpec,
        field: fn(&M) -> &Choice,
        field_mut: fn(&mut M) -> &mut Choice,
    ) -> VariableBuilder<'_, M, String> {
        self.string(spec.name, move |m: &M| field(m).shown(spec))
            .parameter(move |m: &mut M, text| field_mut(m).set_text(text));
        let string_index = self.list.len() - 1;
        self.integer(spec.code_name, move |m: &M| field(m).code())
            .parameter(move |m: &mut M, code| field_mut(m).set_code(code))
            .min(0)
            .max(spec.options.len() as i32)
            .description(spec.code_description());
        VariableBuilder::at(self, string_index)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const ARM: ChoiceSpec = ChoiceSpec {
        name: "arm",
        code_name: "arm_code",
        options: &["lab9", "orbit9"],
    };

    #[test]
    fn code_zero_leaves_the_choice_to_the_string() {
        let mut c = Choice::new("lab9");
        assert_eq!(c.value(&ARM).unwrap(), "lab9");
        c.set_text("/some/arm.toml".into());
        assert_eq!(c.value(&ARM).unwrap(), "/some/arm.toml");
    }

    #[test]
    fn a_code_selects_over_the_start_value_and_agrees_with_a_set_string() {
        let mut c = Choice::new("lab9");
        c.set_code(2);
        assert_eq!(c.value(&ARM).unwrap(), "orbit9");
        assert_eq!(c.shown(&ARM), "orbit9");
        c.set_text("orbit9".into());
        assert_eq!(c.value(&ARM).unwrap(), "orbit9");
    }

    #[test]
    fn a_set_string_that_contradicts_the_code_is_an_error_naming_both() {
        let mut c = Choice::new("lab9");
        c.set_text("lab9".into());
        c.set_code(2);
        let e = c.value(&ARM).unwrap_err();
        assert!(
            e.contains("'arm' = 'lab9'") && e.contains("'arm_code' = 2 (orbit9)"),
            "{e}"
        );
        assert_eq!(c.shown(&ARM), "lab9");
    }

    #[test]
    fn codes_and_options_correspond() {
        assert_eq!(ARM.code_of("orbit9"), Some(2));
        assert_eq!(ARM.code_of("mars9"), None);
        assert_eq!(ARM.option(1), Some("lab9"));
        assert_eq!(ARM.option(0), None);
        assert_eq!(ARM.option(3), None);
        assert_eq!(ARM.option(-1), None);
        let d = ARM.code_description();
        assert!(d.contains("0 = 'arm' decides, 1 = lab9, 2 = orbit9"), "{d}");
    }
}
