//! The search space of `[tune.space]`: one distribution per scenario path, written as
//! `"agents.avoid.train.ddpg.gamma" = { float = [0.9, 0.999] }`, `{ float = [1e-5, 1e-2], log =
//! true }`, `{ int = [64, 512], log = true }` or `{ choice = [4, 8, 16] }`. Each maps to the
//! distribution Optuna records for it, and a sampled value to the override the trial's jobs get.

use serde::{Deserialize, Serialize};

/// One parameter's distribution, as Optuna names them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum Distribution {
    /// A real in `[lo, hi]`, sampled on a log scale with `log = true` (then `lo > 0`).
    Float {
        /// `[lo, hi]`.
        float: [f64; 2],
        /// Sample `ln x` uniformly-ish instead of `x`.
        #[serde(default)]
        log: bool,
    },
    /// An integer in `[lo, hi]` (both included).
    Int {
        /// `[lo, hi]`.
        int: [i64; 2],
        /// Sample on a log scale (then `lo ≥ 1`).
        #[serde(default)]
        log: bool,
    },
    /// One of the listed values (numbers, strings or booleans).
    Choice {
        /// The choices, in order; a trial records the index.
        choice: Vec<toml::Value>,
    },
}

impl Distribution {
    /// What is wrong with the bounds or the choices, if anything.
    pub fn invalid(&self) -> Option<String> {
        match self {
            Self::Float {
                float: [lo, hi],
                log,
            } => {
                if !(lo.is_finite() && hi.is_finite() && lo < hi) {
                    Some(format!(
                        "float = [lo, hi] with lo < hi, both finite; found [{lo}, {hi}]"
                    ))
                } else if *log && *lo <= 0.0 {
                    Some(format!("log = true needs lo > 0; found lo = {lo}"))
                } else {
                    None
                }
            }
            Self::Int { int: [lo, hi], log } => {
                if lo > hi {
                    Some(format!("int = [lo, hi] with lo ≤ hi; found [{lo}, {hi}]"))
                } else if *log && *lo < 1 {
                    Some(format!("log = true needs lo ≥ 1; found lo = {lo}"))
                } else {
                    None
                }
            }
            Self::Choice { choice } if choice.is_empty() => Some("at least one choice".into()),
            Self::Choice { choice } => choice
                .iter()
                .find(|c| c.is_table() || c.is_array() || c.is_datetime())
                .map(|c| format!("choices that are numbers, strings or booleans; found {c}")),
        }
    }

    /// The interval the samplers work in: `ln` of the bounds on a log scale; for integers the
    /// bounds widened by one half so that rounding gives every integer its share; for choices
    /// the index range.
    pub fn internal_bounds(&self) -> (f64, f64) {
        match self {
            Self::Float {
                float: [lo, hi],
                log: false,
            } => (*lo, *hi),
            Self::Float {
                float: [lo, hi],
                log: true,
            } => (lo.ln(), hi.ln()),
            Self::Int {
                int: [lo, hi],
                log: false,
            } => (*lo as f64 - 0.5, *hi as f64 + 0.5),
            Self::Int {
                int: [lo, hi],
                log: true,
            } => ((*lo as f64 - 0.5).max(0.5).ln(), (*hi as f64 + 0.5).ln()),
            Self::Choice { choice } => (0.0, choice.len() as f64),
        }
    }

    /// Whether the samplers treat it as categorical.
    pub fn is_categorical(&self) -> bool {
        matches!(self, Self::Choice { .. })
    }

    /// The value Optuna stores for a point `x` of [`Self::internal_bounds`]: the float itself,
    /// the integer (as a float), or the choice's index.
    pub fn to_internal(&self, x: f64) -> f64 {
        let (lo, hi) = self.internal_bounds();
        let x = x.clamp(lo, hi);
        match self {
            Self::Float { log: false, .. } => x,
            Self::Float {
                float: [lo, hi],
                log: true,
            } => x.exp().clamp(*lo, *hi),
            Self::Int { int: [lo, hi], log } => {
                let v = if *log { x.exp() } else { x };
                (v.round() as i64).clamp(*lo, *hi) as f64
            }
            Self::Choice { choice } => (x.floor() as usize).min(choice.len() - 1) as f64,
        }
    }

    /// Where a stored value lies in the samplers' interval (the inverse of
    /// [`Self::to_internal`] up to rounding).
    pub fn to_sampler_space(&self, internal: f64) -> f64 {
        match self {
            Self::Float { log: true, .. } | Self::Int { log: true, .. } => internal.ln(),
            _ => internal,
        }
    }

    /// The scenario value of a stored value (what the trial's override sets).
    pub fn value(&self, internal: f64) -> toml::Value {
        match self {
            Self::Float { .. } => toml::Value::Float(internal),
            Self::Int { .. } => toml::Value::Integer(internal.round() as i64),
            Self::Choice { choice } => {
                choice[(internal.max(0.0) as usize).min(choice.len() - 1)].clone()
            }
        }
    }

    /// The distribution as Optuna writes it: a JSON string inside the journal's JSON.
    pub fn optuna_json(&self) -> String {
        let v = match self {
            Self::Float {
                float: [lo, hi],
                log,
            } => serde_json::json!({
                "name": "FloatDistribution",
                "attributes": {"step": null, "low": lo, "high": hi, "log": log},
            }),
            Self::Int { int: [lo, hi], log } => serde_json::json!({
                "name": "IntDistribution",
                "attributes": {"log": log, "step": 1, "low": lo, "high": hi},
            }),
            Self::Choice { choice } => {
                let c: Vec<serde_json::Value> = choice.iter().map(toml_to_json).collect();
                serde_json::json!({"name": "CategoricalDistribution", "attributes": {"choices": c}})
            }
        };
        v.to_string()
    }

    /// A distribution Optuna wrote (the JSON string of a journal).
    pub fn from_optuna_json(s: &str) -> Result<Self, String> {
        let v: serde_json::Value = serde_json::from_str(s).map_err(|e| e.to_string())?;
        let a = &v["attributes"];
        let f = |k: &str| a[k].as_f64().ok_or_else(|| format!("{s}: no number `{k}`"));
        let log = a["log"].as_bool().unwrap_or(false);
        match v["name"].as_str() {
            Some("FloatDistribution") => Ok(Self::Float {
                float: [f("low")?, f("high")?],
                log,
            }),
            Some("IntDistribution") => Ok(Self::Int {
                int: [f("low")? as i64, f("high")? as i64],
                log,
            }),
            Some("CategoricalDistribution") => {
                let c = a["choices"]
                    .as_array()
                    .ok_or_else(|| format!("{s}: no choices"))?;
                Ok(Self::Choice {
                    choice: c.iter().map(json_to_toml).collect::<Result<_, _>>()?,
                })
            }
            other => Err(format!("{s}: unknown distribution {other:?}")),
        }
    }
}

fn toml_to_json(v: &toml::Value) -> serde_json::Value {
    match v {
        toml::Value::String(s) => s.clone().into(),
        toml::Value::Integer(i) => (*i).into(),
        toml::Value::Float(f) => (*f).into(),
        toml::Value::Boolean(b) => (*b).into(),
        other => other.to_string().into(),
    }
}

fn json_to_toml(v: &serde_json::Value) -> Result<toml::Value, String> {
    Ok(match v {
        serde_json::Value::String(s) => toml::Value::String(s.clone()),
        serde_json::Value::Bool(b) => toml::Value::Boolean(*b),
        serde_json::Value::Number(n) if n.is_i64() => toml::Value::Integer(n.as_i64().unwrap_or(0)),
        serde_json::Value::Number(n) => toml::Value::Float(n.as_f64().unwrap_or(f64::NAN)),
        other => {
            return Err(format!(
                "a choice that is a number, string or boolean; found {other}"
            ))
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn distributions_round_trip_through_optuna_s_json_and_map_values_into_their_bounds() {
        let ds = [
            Distribution::Float {
                float: [1e-5, 1e-2],
                log: true,
            },
            Distribution::Float {
                float: [0.9, 0.999],
                log: false,
            },
            Distribution::Int {
                int: [64, 512],
                log: true,
            },
            Distribution::Int {
                int: [1, 8],
                log: false,
            },
            Distribution::Choice {
                choice: vec![4.into(), "future".into(), true.into()],
            },
        ];
        for d in &ds {
            assert_eq!(d.invalid(), None);
            assert_eq!(
                &Distribution::from_optuna_json(&d.optuna_json()).unwrap(),
                d
            );
            let (lo, hi) = d.internal_bounds();
            for t in [0.0, 0.1, 0.5, 0.9, 1.0] {
                let v = d.to_internal(lo + t * (hi - lo));
                let back = d.to_internal(d.to_sampler_space(v));
                assert_eq!(v, back, "{d:?} at {t}");
            }
        }
        assert_eq!(ds[3].to_internal(0.4), 1.0);
        assert_eq!(ds[3].to_internal(8.49), 8.0);
        assert_eq!(ds[4].value(1.0), toml::Value::from("future"));
        let bad = Distribution::Float {
            float: [0.0, 1.0],
            log: true,
        };
        assert!(bad.invalid().unwrap().contains("lo > 0"));
    }
}
