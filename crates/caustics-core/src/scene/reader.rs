//! Typed, checked reads from a parsed TOML table.
//!
//! Input: a `toml::Table` plus its path in the document (`water.waves[1]`) and the file label.
//! Output: plain values (f32, Vec3, u32, ...) or a [`SceneError`] naming the key path, the
//! expected type or the allowed range. Unknown keys are caught per table with a suggestion of
//! the nearest valid key, so typos never pass silently.

use glam::{Vec2, Vec3};
use toml::{Table, Value};

use super::error::SceneError;

/// A view of one TOML table at a known path in the document.
#[derive(Clone, Copy)]
pub(super) struct TableReader<'a> {
    pub file: &'a str,
    /// Dotted path of the table (`""` for the document root).
    pub path: &'a str,
    pub table: &'a Table,
}

/// A value that can be shown back to the user in a message.
fn show_f32(v: f32) -> String {
    format!("{v}")
}

pub(super) fn show_vec3(v: Vec3) -> String {
    format!("[{}, {}, {}]", v.x, v.y, v.z)
}

/// "a string", "an integer", ... for the TOML type of `v`.
fn type_phrase(v: &Value) -> String {
    let t = v.type_str();
    let article = if t.starts_with(['a', 'e', 'i', 'o', 'u']) {
        "an"
    } else {
        "a"
    };
    format!("{article} {t}")
}

/// Levenshtein distance between two short ASCII-ish strings.
pub(super) fn edit_distance(a: &str, b: &str) -> usize {
    let a: Vec<char> = a.chars().collect();
    let b: Vec<char> = b.chars().collect();
    let mut prev: Vec<usize> = (0..=b.len()).collect();
    let mut cur = vec![0; b.len() + 1];
    for (i, &ca) in a.iter().enumerate() {
        cur[0] = i + 1;
        for (j, &cb) in b.iter().enumerate() {
            let sub = prev[j] + usize::from(ca != cb);
            cur[j + 1] = sub.min(prev[j + 1] + 1).min(cur[j] + 1);
        }
        std::mem::swap(&mut prev, &mut cur);
    }
    prev[b.len()]
}

/// The candidate nearest to `key`, if it is near enough to be a plausible typo.
pub(super) fn suggest(key: &str, candidates: &[&str]) -> Option<String> {
    let lower = key.to_lowercase();
    if let Some(c) = candidates.iter().find(|c| c.to_lowercase() == lower) {
        return Some((*c).to_owned());
    }
    let (best, d) = candidates
        .iter()
        .map(|c| (*c, edit_distance(&lower, c)))
        .min_by_key(|&(_, d)| d)?;
    // Two edits catch a swapped pair of letters; longer keys tolerate proportionally more.
    let limit = 2.max(key.chars().count() / 3);
    (d <= limit && d < key.chars().count()).then(|| best.to_owned())
}

impl<'a> TableReader<'a> {
    pub fn new(file: &'a str, path: &'a str, table: &'a Table) -> Self {
        Self { file, path, table }
    }

    /// The dotted path of `key` inside this table.
    pub fn key_path(&self, key: &str) -> String {
        if self.path.is_empty() {
            key.to_owned()
        } else {
            format!("{}.{key}", self.path)
        }
    }

    pub fn has(&self, key: &str) -> bool {
        self.table.contains_key(key)
    }

    pub fn get(&self, key: &str) -> Option<&'a Value> {
        self.table.get(key)
    }

    /// Fails on the first key (in sorted order, so messages are reproducible) not in `known`.
    pub fn check_keys(&self, known: &[&str]) -> Result<(), SceneError> {
        match self.table.keys().find(|k| !known.contains(&k.as_str())) {
            None => Ok(()),
            Some(key) => Err(SceneError::UnknownKey {
                file: self.file.to_owned(),
                table: if self.path.is_empty() {
                    "top level".to_owned()
                } else {
                    self.path.to_owned()
                },
                key: key.clone(),
                suggestion: suggest(key, known),
            }),
        }
    }

    pub fn invalid(&self, key: &str, message: String) -> SceneError {
        SceneError::Invalid {
            file: self.file.to_owned(),
            key: self.key_path(key),
            message,
        }
    }

    pub fn type_error(&self, key: &str, expected: &str, found: &Value) -> SceneError {
        SceneError::Type {
            file: self.file.to_owned(),
            key: self.key_path(key),
            expected: expected.to_owned(),
            found: type_phrase(found),
        }
    }

    pub fn missing(&self, key: &str) -> SceneError {
        SceneError::MissingKey {
            file: self.file.to_owned(),
            key: self.key_path(key),
            what: "key",
        }
    }

    /// A finite f32 from a TOML integer or float; NaN, infinities and values beyond f32 are
    /// rejected because every later stage assumes finite numbers.
    fn number(&self, key: &str, v: &Value, expected: &str) -> Result<f32, SceneError> {
        let x = match v {
            Value::Float(f) => *f,
            Value::Integer(i) => *i as f64,
            other => return Err(self.type_error(key, expected, other)),
        };
        let y = x as f32;
        if !x.is_finite() || !y.is_finite() {
            return Err(self.invalid(
                key,
                format!(
                    "{} = {x} is not a finite number: use a finite value",
                    self.key_path(key)
                ),
            ));
        }
        Ok(y)
    }

    pub fn f32_opt(&self, key: &str) -> Result<Option<f32>, SceneError> {
        self.get(key)
            .map(|v| self.number(key, v, "a number"))
            .transpose()
    }

    pub fn f32_or(&self, key: &str, default: f32) -> Result<f32, SceneError> {
        Ok(self.f32_opt(key)?.unwrap_or(default))
    }

    /// An array of exactly `N` numbers.
    fn array<const N: usize>(&self, key: &str, v: &Value) -> Result<[f32; N], SceneError> {
        let expected = format!("an array of {N} numbers");
        let Value::Array(items) = v else {
            return Err(self.type_error(key, &expected, v));
        };
        if items.len() != N {
            return Err(SceneError::Type {
                file: self.file.to_owned(),
                key: self.key_path(key),
                expected,
                found: format!("an array of {} values", items.len()),
            });
        }
        let mut out = [0.0; N];
        for (o, item) in out.iter_mut().zip(items) {
            *o = self.number(key, item, &expected)?;
        }
        Ok(out)
    }

    pub fn vec3_opt(&self, key: &str) -> Result<Option<Vec3>, SceneError> {
        self.get(key)
            .map(|v| self.array::<3>(key, v).map(Vec3::from))
            .transpose()
    }

    pub fn vec3_req(&self, key: &str) -> Result<Vec3, SceneError> {
        self.vec3_opt(key)?.ok_or_else(|| self.missing(key))
    }

    pub fn vec3_or(&self, key: &str, default: Vec3) -> Result<Vec3, SceneError> {
        Ok(self.vec3_opt(key)?.unwrap_or(default))
    }

    pub fn vec2_or(&self, key: &str, default: Vec2) -> Result<Vec2, SceneError> {
        Ok(self
            .get(key)
            .map(|v| self.array::<2>(key, v).map(Vec2::from))
            .transpose()?
            .unwrap_or(default))
    }

    /// Either one number (used for all three components) or an array of three.
    pub fn splat3_opt(&self, key: &str) -> Result<Option<Vec3>, SceneError> {
        match self.get(key) {
            None => Ok(None),
            Some(Value::Array(_)) => self.vec3_opt(key),
            Some(v) => self
                .number(key, v, "a number or an array of 3 numbers")
                .map(|x| Some(Vec3::splat(x))),
        }
    }

    pub fn splat3_or(&self, key: &str, default: Vec3) -> Result<Vec3, SceneError> {
        Ok(self.splat3_opt(key)?.unwrap_or(default))
    }

    pub fn bool_or(&self, key: &str, default: bool) -> Result<bool, SceneError> {
        match self.get(key) {
            None => Ok(default),
            Some(Value::Boolean(b)) => Ok(*b),
            Some(v) => Err(self.type_error(key, "a boolean (true or false)", v)),
        }
    }

    /// An integer in `lo..=hi`; `hint` says which values are allowed when it is not.
    pub fn int_in(
        &self,
        key: &str,
        lo: i64,
        hi: i64,
        hint: &str,
    ) -> Result<Option<i64>, SceneError> {
        match self.get(key) {
            None => Ok(None),
            Some(Value::Integer(i)) if (lo..=hi).contains(i) => Ok(Some(*i)),
            Some(Value::Integer(i)) => Err(self.invalid(
                key,
                format!("{} = {i} is out of range: {hint}", self.key_path(key)),
            )),
            Some(v) => Err(self.type_error(key, "an integer", v)),
        }
    }

    pub fn u32_in(&self, key: &str, lo: u32, hi: u32, default: u32) -> Result<u32, SceneError> {
        let hint = format!("use an integer from {lo} to {hi}");
        Ok(self
            .int_in(key, lo.into(), hi.into(), &hint)?
            .map_or(default, |i| i as u32))
    }

    /// A non-negative integer such as a seed or a photon count.
    pub fn u64_or(&self, key: &str, min: u64, default: u64) -> Result<u64, SceneError> {
        let hint = format!("use an integer >= {min}");
        Ok(self
            .int_in(key, min as i64, i64::MAX, &hint)?
            .map_or(default, |i| i as u64))
    }

    pub fn str_opt(&self, key: &str) -> Result<Option<&'a str>, SceneError> {
        match self.get(key) {
            None => Ok(None),
            Some(Value::String(s)) => Ok(Some(s.as_str())),
            Some(v) => Err(self.type_error(key, "a string", v)),
        }
    }

    pub fn str_req(&self, key: &str) -> Result<&'a str, SceneError> {
        self.str_opt(key)?.ok_or_else(|| self.missing(key))
    }

    /// A sub-table (`[a.b]` or an inline `b = { ... }`), if present.
    pub fn table_opt(&self, key: &str) -> Result<Option<&'a Table>, SceneError> {
        match self.get(key) {
            None => Ok(None),
            Some(Value::Table(t)) => Ok(Some(t)),
            Some(v) => Err(self.type_error(key, "a table", v)),
        }
    }

    /// An array of tables (`[[a.b]]`), empty if absent.
    pub fn tables(&self, key: &str) -> Result<Vec<&'a Table>, SceneError> {
        match self.get(key) {
            None => Ok(Vec::new()),
            Some(Value::Array(items)) => items
                .iter()
                .map(|v| match v {
                    Value::Table(t) => Ok(t),
                    other => Err(self.type_error(key, "an array of tables", other)),
                })
                .collect(),
            Some(v) => Err(self.type_error(key, "an array of tables ([[...]])", v)),
        }
    }

    // Range checks. Each names the key, the value and the allowed range.

    pub fn positive(&self, key: &str, v: f32) -> Result<f32, SceneError> {
        if v > 0.0 {
            Ok(v)
        } else {
            Err(self.invalid(
                key,
                format!(
                    "{} = {} must be greater than 0",
                    self.key_path(key),
                    show_f32(v)
                ),
            ))
        }
    }

    pub fn non_negative(&self, key: &str, v: f32) -> Result<f32, SceneError> {
        if v >= 0.0 {
            Ok(v)
        } else {
            Err(self.invalid(
                key,
                format!("{} = {} must be 0 or more", self.key_path(key), show_f32(v)),
            ))
        }
    }

    pub fn in_range(&self, key: &str, v: f32, lo: f32, hi: f32) -> Result<f32, SceneError> {
        if (lo..=hi).contains(&v) {
            Ok(v)
        } else {
            Err(self.invalid(
                key,
                format!(
                    "{} = {} is out of range: use a value from {lo} to {hi}",
                    self.key_path(key),
                    show_f32(v)
                ),
            ))
        }
    }

    /// A value strictly between `lo` and `hi`.
    pub fn open_range(&self, key: &str, v: f32, lo: f32, hi: f32) -> Result<f32, SceneError> {
        if v > lo && v < hi {
            Ok(v)
        } else {
            Err(self.invalid(
                key,
                format!(
                    "{} = {} is out of range: use a value strictly between {lo} and {hi}",
                    self.key_path(key),
                    show_f32(v)
                ),
            ))
        }
    }

    pub fn vec3_non_negative(&self, key: &str, v: Vec3) -> Result<Vec3, SceneError> {
        if v.min_element() >= 0.0 {
            Ok(v)
        } else {
            Err(self.invalid(
                key,
                format!(
                    "{} = {} must have every component 0 or more",
                    self.key_path(key),
                    show_vec3(v)
                ),
            ))
        }
    }

    pub fn vec3_positive(&self, key: &str, v: Vec3) -> Result<Vec3, SceneError> {
        if v.min_element() > 0.0 {
            Ok(v)
        } else {
            Err(self.invalid(
                key,
                format!(
                    "{} = {} must have every component greater than 0",
                    self.key_path(key),
                    show_vec3(v)
                ),
            ))
        }
    }

    pub fn vec3_unit_range(&self, key: &str, v: Vec3) -> Result<Vec3, SceneError> {
        if v.min_element() >= 0.0 && v.max_element() <= 1.0 {
            Ok(v)
        } else {
            Err(self.invalid(
                key,
                format!(
                    "{} = {} is out of range: every component must be from 0 to 1",
                    self.key_path(key),
                    show_vec3(v)
                ),
            ))
        }
    }

    /// A direction, normalised; the zero vector has no direction and is rejected.
    pub fn direction(&self, key: &str, v: Vec3) -> Result<Vec3, SceneError> {
        v.try_normalize().ok_or_else(|| {
            self.invalid(
                key,
                format!(
                    "{} = {} has no direction: use a non-zero vector",
                    self.key_path(key),
                    show_vec3(v)
                ),
            )
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn edit_distance_and_suggestions() {
        assert_eq!(edit_distance("kitten", "sitting"), 3);
        assert_eq!(edit_distance("", "abc"), 3);
        assert_eq!(edit_distance("same", "same"), 0);
        let keys = ["amplitude", "wavelength", "direction", "phase", "steepness"];
        assert_eq!(suggest("wavelenght", &keys).as_deref(), Some("wavelength"));
        assert_eq!(suggest("Phase", &keys).as_deref(), Some("phase"));
        assert_eq!(suggest("colour", &keys), None);
    }
}
