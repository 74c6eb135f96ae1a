//! `[systems]`: short names for controller specs
//! (`suite-system = "two_agent:avoid_suite,reach_suite"`).
//!
//! A scenario names a system wherever it names a controller: `eval.controllers`, `[[regress]]
//! controller`, `report.headline`, `tune.objective.controller`, also as `shielded:<name>`.
//! The runner builds the spec; results, reports and the CLI carry the name (a controller without
//! a name keeps its spec), and each eval job's record keeps the table as the reports' legend.
//! A name stands for a label only: the random draws of a controller do not depend on it.

use std::collections::BTreeMap;

use crate::control::spec::SHIELDED_PREFIX;
use crate::control::ControllerSpec;

/// Words a system may not be called, because a controller spec already means them.
pub const RESERVED: [&str; 3] = ["straight_line", "potential_field", "rrt_connect"];

/// A scenario's systems: name → controller spec as written (canonical where it parses).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Systems(BTreeMap<String, String>);

/// The spec as the parser writes it back (`shielded:` and spacing alike), or `s` unchanged
/// where it does not parse (the scenario check reports it).
fn canonical(s: &str) -> String {
    s.parse::<ControllerSpec>()
        .map_or_else(|_| s.to_string(), |c| c.to_string())
}

impl Systems {
    /// The systems of a `[systems]` table (`name -> spec`).
    pub fn new(map: &BTreeMap<String, String>) -> Self {
        Self(map.iter().map(|(n, s)| (n.clone(), canonical(s))).collect())
    }

    /// The systems of a merged scenario value, before it is typed (entries that are not
    /// strings are left to the typed check).
    pub fn of_value(v: &toml::Value) -> Self {
        let map = v
            .get("systems")
            .and_then(|s| s.as_table())
            .map(|t| {
                t.iter()
                    .filter_map(|(n, s)| s.as_str().map(|s| (n.clone(), s.to_string())))
                    .collect()
            })
            .unwrap_or_default();
        Self::new(&map)
    }

    /// Whether no system is named.
    pub fn is_empty(&self) -> bool {
        self.0.is_empty()
    }

    /// The controller spec `s` stands for: a name (or `shielded:<name>`) expanded, anything
    /// else as written.
    pub fn expand(&self, s: &str) -> String {
        if let Some(spec) = self.0.get(s) {
            return spec.clone();
        }
        match s.strip_prefix(SHIELDED_PREFIX).and_then(|n| self.0.get(n)) {
            Some(spec) => format!("{SHIELDED_PREFIX}{spec}"),
            None => s.to_string(),
        }
    }

    /// The label of the controller `s` (a name or a spec): the name of its spec (or
    /// `shielded:<name>`), else its canonical spec.
    pub fn label(&self, s: &str) -> String {
        let spec = canonical(&self.expand(s));
        let name_of = |spec: &str| self.0.iter().find(|(_, v)| *v == spec).map(|(n, _)| n);
        if let Some(n) = name_of(&spec) {
            return n.clone();
        }
        match spec.strip_prefix(SHIELDED_PREFIX).and_then(name_of) {
            Some(n) => format!("{SHIELDED_PREFIX}{n}"),
            None => spec,
        }
    }

    /// Rewrites the controller names of a merged scenario value: `eval.controllers` to specs
    /// (what the runner builds), the rules, headline and tune objective to labels (what the
    /// results carry).
    pub fn apply(&self, v: &mut toml::Value) {
        if self.is_empty() {
            return;
        }
        let rewrite = |slot: Option<&mut toml::Value>, f: &dyn Fn(&str) -> String| {
            if let Some(slot) = slot {
                if let Some(s) = slot.as_str().map(f) {
                    *slot = toml::Value::String(s);
                }
            }
        };
        if let Some(list) = v
            .get_mut("eval")
            .and_then(|e| e.get_mut("controllers"))
            .and_then(|c| c.as_array_mut())
        {
            for c in list.iter_mut() {
                rewrite(Some(c), &|s| self.expand(s));
            }
        }
        if let Some(rules) = v.get_mut("regress").and_then(|r| r.as_array_mut()) {
            for r in rules.iter_mut() {
                rewrite(r.get_mut("controller"), &|s| self.label(s));
            }
        }
        rewrite(
            v.get_mut("report").and_then(|r| r.get_mut("headline")),
            &|s| self.label(s),
        );
        rewrite(
            v.get_mut("tune")
                .and_then(|t| t.get_mut("objective"))
                .and_then(|o| o.get_mut("controller")),
            &|s| self.label(s),
        );
    }

    /// The first problem with the table: a name that is not a plain name or is a controller
    /// word, a spec that does not parse or is given two names. `(field, expected, found)`.
    pub fn check(map: &BTreeMap<String, String>) -> Result<(), (String, String, String)> {
        let mut seen = BTreeMap::<String, &str>::new();
        for (name, spec) in map {
            let plain = !name.is_empty()
                && name
                    .chars()
                    .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_');
            if !plain || RESERVED.contains(&name.as_str()) {
                return Err((
                    format!("systems.{name}"),
                    format!(
                        "a name of letters, digits, '-' or '_' other than {}",
                        RESERVED.join(", ")
                    ),
                    format!("{name:?}"),
                ));
            }
            let c = spec.parse::<ControllerSpec>().map_err(|e| {
                (
                    format!("systems.{name}"),
                    crate::control::spec::EXPECTED.to_string(),
                    e,
                )
            })?;
            if let Some(other) = seen.insert(c.to_string(), name) {
                return Err((
                    format!("systems.{name}"),
                    "one name per controller spec".into(),
                    format!("{spec:?}, already called {other:?}"),
                ));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn suite() -> Systems {
        Systems::new(&BTreeMap::from([
            (
                "suite".to_string(),
                "two_agent:avoid_suite,reach_suite".to_string(),
            ),
            ("paper".to_string(), "two_agent:avoid,reach".to_string()),
        ]))
    }

    #[test]
    fn a_name_and_its_shielded_form_expand_to_the_spec_and_label_back_to_the_name() {
        let s = suite();
        assert_eq!(s.expand("suite"), "two_agent:avoid_suite,reach_suite");
        assert_eq!(s.expand("shielded:paper"), "shielded:two_agent:avoid,reach");
        assert_eq!(s.expand("rrt_connect"), "rrt_connect");
        assert_eq!(s.label("two_agent:avoid_suite,reach_suite"), "suite");
        assert_eq!(s.label("shielded:two_agent:avoid,reach"), "shielded:paper");
        assert_eq!(s.label("shielded:paper"), "shielded:paper");
        assert_eq!(s.label("agent:avoid"), "agent:avoid");
    }

    #[test]
    fn apply_gives_the_runner_specs_and_the_rules_names() {
        let mut v: toml::Value = toml::from_str(
            r#"
            systems = { suite = "two_agent:avoid_suite,reach_suite" }
            eval = { controllers = ["suite", "shielded:suite", "straight_line"] }
            report = { headline = "two_agent:avoid_suite,reach_suite" }
            [[regress]]
            controller = "shielded:two_agent:avoid_suite,reach_suite"
            "#,
        )
        .unwrap();
        Systems::of_value(&v).apply(&mut v);
        let c: Vec<&str> = v["eval"]["controllers"]
            .as_array()
            .unwrap()
            .iter()
            .filter_map(|c| c.as_str())
            .collect();
        assert_eq!(
            c,
            [
                "two_agent:avoid_suite,reach_suite",
                "shielded:two_agent:avoid_suite,reach_suite",
                "straight_line"
            ]
        );
        assert_eq!(
            v["regress"][0]["controller"].as_str(),
            Some("shielded:suite")
        );
        assert_eq!(v["report"]["headline"].as_str(), Some("suite"));
    }

    #[test]
    fn a_reserved_word_a_bad_spec_and_a_second_name_for_one_spec_are_refused() {
        let check = |pairs: &[(&str, &str)]| {
            Systems::check(
                &pairs
                    .iter()
                    .map(|(n, s)| (n.to_string(), s.to_string()))
                    .collect(),
            )
        };
        assert!(check(&[("suite", "two_agent:a,b")]).is_ok());
        assert_eq!(
            check(&[("rrt_connect", "agent:a")]).unwrap_err().0,
            "systems.rrt_connect"
        );
        assert_eq!(check(&[("x", "two_agent:a")]).unwrap_err().0, "systems.x");
        let (field, _, found) = check(&[("a", "agent:p"), ("b", "agent:p")]).unwrap_err();
        assert_eq!(field, "systems.b");
        assert!(found.contains("\"a\""), "{found}");
    }
}
