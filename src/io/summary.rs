//! `summary.json`: what a run did, written atomically by rank 0 when the run ends (normally
//! or not).

use std::path::Path;

use serde::{Deserialize, Serialize};

use super::atomic::write_atomic;
use super::{IoError, Result};

/// The content of `summary.json`. Field names are the JSON keys; units are in the names
/// where a quantity has one.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunSummary {
    /// The case's name.
    pub case_name: String,
    /// Number of LBM time steps done (-).
    pub steps: u64,
    /// Simulated physical time reached (s).
    pub simulated_time_s: f64,
    /// Wall-clock time of the run (s).
    pub wall_time_s: f64,
    /// Million lattice-node updates per second over the whole run (all ranks together).
    pub mlups: f64,
    /// Number of MPI ranks.
    pub ranks: u64,
    /// Number of threads per rank.
    pub threads: u64,
    /// Relative drift of the total fluid mass, (M_end − M_start) / M_start (-).
    /// JSON has no NaN: a non-finite value is written as `null` and read back as NaN.
    #[serde(with = "nan_as_null")]
    pub mass_drift: f64,
    /// True when the run reached its end time; false after a blow-up or another error.
    pub ended_normally: bool,
    /// Optional one-line explanation (e.g. the reason the run stopped).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub message: Option<String>,
    /// The row split at the end, first global row of every rank then the row count
    /// (absent for DEM-only runs); differs from the even split after `[balance]` re-splits.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub row_starts: Vec<u64>,
    /// How many times the rows were re-split by cost during this run (`[balance]`).
    #[serde(default)]
    pub row_resplits: u64,
    /// Wall time per stage of the time loop, one entry per rank in rank order (s). Empty
    /// for DEM-only runs.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub stage_seconds: Vec<StageSeconds>,
    /// What the multi-direct forcing iterated to a residual did (`ibm.slip_tolerance` > 0;
    /// absent otherwise).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ibm_forcing: Option<IbmForcingSummary>,
}

/// The passes of the multi-direct forcing iterated to a residual over a run
/// (`ibm.slip_tolerance`), the same on every rank.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct IbmForcingSummary {
    /// Coupled steps forced in this run (since the start or restart).
    pub steps: u64,
    /// Mean forcing passes per step.
    pub mean_passes: f64,
    /// Most passes of one step.
    pub max_passes: u64,
    /// Steps that ended at the cap `ibm.iterations` with the slip still above the tolerance.
    pub capped_steps: u64,
    /// Largest final max-marker slip of a step (m/s).
    pub max_final_slip: f64,
}

/// Wall time one rank spent in each stage of the time loop, s. The stages follow the
/// coupling procedure (DESIGN.md, S1–S13); a fluid-only run has only `sweep` and
/// `checks_output`. Timings vary run to run; the results do not depend on them.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct StageSeconds {
    /// S3–S8: particle selection, migration, ghosts and the DEM sub-cycles.
    pub dem: f64,
    /// With particles: the halo exchange and boundary fill (S13), and ρ, u* into the IBM
    /// windows.
    pub fields: f64,
    /// S9: markers, the window exchanges between IBM partners, the fused
    /// interpolate–force–spread passes, the loads' exchange, with the waits (minus the
    /// rows swept while waiting).
    pub forcing: f64,
    /// Collide and stream (with the rows swept while waiting); in fluid-only runs also the
    /// halo exchange and boundary fill.
    pub sweep: f64,
    /// Guards, particles.csv, fields, PNG, checkpoints, signal checks, rebalancing.
    pub checks_output: f64,
}

impl StageSeconds {
    /// Number of stages.
    pub const COUNT: usize = 5;

    /// The stages as (name, seconds), in loop order.
    pub fn named(&self) -> [(&'static str, f64); Self::COUNT] {
        [
            ("dem", self.dem),
            ("fields", self.fields),
            ("forcing", self.forcing),
            ("sweep", self.sweep),
            ("checks_output", self.checks_output),
        ]
    }

    /// The stages as numbers (for gathering), in [`StageSeconds::named`] order.
    pub fn to_array(&self) -> [f64; Self::COUNT] {
        self.named().map(|(_, v)| v)
    }

    /// Inverse of [`StageSeconds::to_array`].
    pub fn from_array(a: &[f64]) -> Self {
        Self {
            dem: a[0],
            fields: a[1],
            forcing: a[2],
            sweep: a[3],
            checks_output: a[4],
        }
    }
}

mod nan_as_null {
    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(v: &f64, s: S) -> Result<S::Ok, S::Error> {
        if v.is_finite() {
            s.serialize_f64(*v)
        } else {
            s.serialize_none()
        }
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
        Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
    }
}

impl RunSummary {
    /// The JSON text (pretty-printed, with a trailing newline).
    pub fn to_json(&self) -> String {
        let mut s = serde_json::to_string_pretty(self).expect("a RunSummary always serialises");
        s.push('\n');
        s
    }

    /// Reads a `summary.json` file.
    pub fn read(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref();
        let text =
            std::fs::read_to_string(path).map_err(|e| IoError::fs(path, "cannot read", e))?;
        serde_json::from_str(&text).map_err(|source| IoError::Json {
            path: path.to_path_buf(),
            source,
        })
    }
}

/// Writes `summary` to `path` (normally `<output dir>/summary.json`) atomically. Rank 0 only.
pub fn write_summary(path: impl AsRef<Path>, summary: &RunSummary) -> Result<()> {
    write_atomic(path.as_ref(), summary.to_json().as_bytes())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> RunSummary {
        RunSummary {
            row_starts: vec![0, 10],
            row_resplits: 0,
            stage_seconds: vec![StageSeconds::from_array(&[1.0, 2.0, 3.0, 4.0, 5.0])],
            case_name: "dkt".into(),
            steps: 1000,
            simulated_time_s: 0.5,
            wall_time_s: 12.25,
            mlups: 33.5,
            ranks: 2,
            threads: 1,
            mass_drift: -1.5e-12,
            ended_normally: true,
            message: None,
            ibm_forcing: None,
        }
    }

    #[test]
    fn json_keys_and_round_trip() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("summary.json");
        write_summary(&p, &sample()).unwrap();
        let v: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&p).unwrap()).unwrap();
        for key in [
            "case_name",
            "steps",
            "simulated_time_s",
            "wall_time_s",
            "mlups",
            "ranks",
            "threads",
            "mass_drift",
            "ended_normally",
        ] {
            assert!(v.get(key).is_some(), "missing {key}");
        }
        assert!(v.get("message").is_none());
        assert_eq!(RunSummary::read(&p).unwrap(), sample());
    }

    #[test]
    fn blown_up_run_with_nan_drift() {
        let mut s = sample();
        s.mass_drift = f64::NAN;
        s.ended_normally = false;
        s.message = Some("NaN in rho at step 17, x=3, y=4".into());
        let json = s.to_json();
        assert!(json.contains("\"mass_drift\": null"), "{json}");
        let back: RunSummary = serde_json::from_str(&json).unwrap();
        assert!(back.mass_drift.is_nan());
        assert_eq!(back.message, s.message);
    }
}
