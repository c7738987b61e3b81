//! The physics parameters of a case: every key that changes the computed state, as a sorted
//! list of `dotted.key = value` pairs, and a hash of it. A checkpoint stores the case (its
//! TOML text) and this hash; a restart whose hash differs is refused naming the keys that
//! differ (see `coupling::checkpoint`), as LAMMPS and OpenFOAM refuse a restart file of
//! another case.
//!
//! Everything is physics except what only says when to stop, where and how often to write,
//! how to guard or how to split the work: `name`, `time.end`, `[output]`, `[checkpoint]`,
//! `[limits]`, `[balance]` (the row split never changes a bit), `fluid.streaming` (nor does
//! the streaming scheme), `fluid.storage` (the precision of the stored populations, which a
//! restart may change: checkpoints hold f64). A key added to the schema
//! later counts as physics unless it is added here.

use std::collections::BTreeMap;

use super::Case;

/// Top-level tables and keys that do not change the computed state.
const NOT_PHYSICS: &[&str] = &[
    "name",
    "time.end",
    // The streaming scheme gives the same bits (tests/results_digest.rs): a restart may
    // switch it.
    "fluid.streaming",
    // The storage precision changes the bits (f32 rounding) but not the case: checkpoints
    // hold canonical f64 populations, so a run may continue in the other precision.
    "fluid.storage",
    "output",
    "checkpoint",
    "limits",
    "balance",
];

/// The physics parameters of `case`, `dotted.key` → value (TOML text).
pub fn physics_params(case: &Case) -> BTreeMap<String, String> {
    let v = toml::Value::try_from(case).expect("a case serialises to TOML");
    params_of_value(&v)
}

/// The physics parameters of a case given as TOML text (as a checkpoint stores it); `None`
/// when the text does not parse.
///
/// The text is read through today's schema first, so a key added since the checkpoint was
/// written takes its default. Every new key's default is the behaviour of the code before it
/// (the stored digests of `tests/results_digest.rs` hold that), so a checkpoint of an older
/// build compares equal to the same case today instead of naming `key (absent → default)`.
/// A text today's schema refuses (a key since removed) is compared as it stands, and the
/// key is named.
pub fn physics_params_of_text(text: &str) -> Option<BTreeMap<String, String>> {
    let t: toml::Table = toml::from_str(text).ok()?;
    let v = toml::Value::Table(t);
    if let Ok(case) = v.clone().try_into::<Case>() {
        return Some(physics_params(&case));
    }
    Some(params_of_value(&v))
}

fn params_of_value(v: &toml::Value) -> BTreeMap<String, String> {
    let mut out = BTreeMap::new();
    flatten("", v, &mut out);
    out.retain(|k, _| {
        !NOT_PHYSICS
            .iter()
            .any(|n| k == n || k.strip_prefix(n).is_some_and(|r| r.starts_with('.')))
    });
    out
}

fn flatten(prefix: &str, v: &toml::Value, out: &mut BTreeMap<String, String>) {
    match v {
        toml::Value::Table(t) => {
            for (k, x) in t {
                let key = if prefix.is_empty() {
                    k.clone()
                } else {
                    format!("{prefix}.{k}")
                };
                flatten(&key, x, out);
            }
        }
        // Arrays of tables (`[[particles]]`) are addressed as `particles[3].density`;
        // arrays of numbers stay one value.
        toml::Value::Array(a) if a.iter().any(|x| x.is_table()) => {
            for (i, x) in a.iter().enumerate() {
                flatten(&format!("{prefix}[{i}]"), x, out);
            }
        }
        other => {
            out.insert(prefix.to_string(), other.to_string());
        }
    }
}

/// A hash of the parameters (hex, 16 digits): 64-bit FNV-1a over the `key=value` lines.
/// Written out here (five lines) because it must stay the same across builds and Rust
/// versions, which `std`'s hasher does not promise, and it guards against mistakes, not
/// against an adversary.
pub fn params_hash(params: &BTreeMap<String, String>) -> String {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for (k, v) in params {
        for b in k.bytes().chain([b'=']).chain(v.bytes()).chain([b'\n']) {
            h = (h ^ b as u64).wrapping_mul(0x0000_0100_0000_01b3);
        }
    }
    format!("{h:016x}")
}

/// The keys whose values differ between `old` and `new` (present in one only included), in
/// key order, each as `key (old → new)`.
pub fn differing_keys(
    old: &BTreeMap<String, String>,
    new: &BTreeMap<String, String>,
) -> Vec<String> {
    let mut keys: Vec<&String> = old.keys().chain(new.keys()).collect();
    keys.sort();
    keys.dedup();
    keys.into_iter()
        .filter(|k| old.get(*k) != new.get(*k))
        .map(|k| {
            let show =
                |m: &BTreeMap<String, String>| m.get(k).cloned().unwrap_or_else(|| "absent".into());
            format!("{k} ({} → {})", show(old), show(new))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    const CASE: &str = "name = \"a\"\n[domain]\nlx = 0.01\nly = 0.01\nh = 0.001\n\
                        [fluid]\ntau = 0.8\n[time]\nend = 1.0\n";

    #[test]
    fn tau_is_physics_time_end_and_output_are_not() {
        let a = crate::config::load_str(CASE, "t", &[]).unwrap();
        let b = crate::config::load_str(CASE, "t", &["fluid.tau=0.9".into()]).unwrap();
        let c = crate::config::load_str(
            CASE,
            "t",
            &[
                "time.end=2.0".into(),
                "output.dir=x".into(),
                "name=b".into(),
            ],
        )
        .unwrap();
        let (pa, pb, pc) = (physics_params(&a), physics_params(&b), physics_params(&c));
        assert_eq!(params_hash(&pa), params_hash(&pc));
        assert_ne!(params_hash(&pa), params_hash(&pb));
        assert_eq!(differing_keys(&pa, &pb), vec!["fluid.tau (0.8 → 0.9)"]);
        // The stored text round-trips to the same parameters.
        let text = toml::to_string(&a).unwrap();
        assert_eq!(physics_params_of_text(&text).unwrap(), pa);
    }

    /// Broke at the merge of `ibm.slip_tolerance` and `ibm.solver`: a checkpoint written
    /// before those keys existed was refused, "ibm.slip_tolerance (absent → 0.0)".
    #[test]
    fn checkpoint_text_of_an_older_schema_compares_equal_when_new_keys_hold_their_defaults() {
        let a = crate::config::load_str(CASE, "t", &[]).unwrap();
        let mut t: toml::Table = toml::from_str(&toml::to_string(&a).unwrap()).unwrap();
        let ibm = t.get_mut("ibm").and_then(|v| v.as_table_mut()).unwrap();
        assert!(ibm.remove("slip_tolerance").is_some() && ibm.remove("solver").is_some());
        let old_text = toml::to_string(&t).unwrap();
        let pa = physics_params(&a);
        let old = physics_params_of_text(&old_text).unwrap();
        assert!(
            differing_keys(&old, &pa).is_empty(),
            "{:?}",
            differing_keys(&old, &pa)
        );
        // A changed value is still named, and so is a key today's schema does not know.
        let b = crate::config::load_str(CASE, "t", &["ibm.slip_tolerance=1e-4".into()]).unwrap();
        assert_eq!(
            differing_keys(&old, &physics_params(&b)),
            vec!["ibm.slip_tolerance (0.0 → 0.0001)"]
        );
        t.get_mut("ibm")
            .and_then(|v| v.as_table_mut())
            .unwrap()
            .insert("removed_key".into(), toml::Value::Integer(3));
        let gone = physics_params_of_text(&toml::to_string(&t).unwrap()).unwrap();
        assert!(differing_keys(&gone, &pa)
            .iter()
            .any(|k| k.starts_with("ibm.removed_key (3 → absent)")));
    }
}
