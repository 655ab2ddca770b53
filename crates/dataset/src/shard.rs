//! Which scenes one process generates: `K/N` takes the scenes with index i mod N = K.

use std::str::FromStr;

use crate::DatasetError;

/// Shard K of N.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    /// This shard, 0-based.
    pub k: u64,
    /// Number of shards.
    pub n: u64,
}

impl Shard {
    /// The whole plan.
    pub const ALL: Shard = Shard { k: 0, n: 1 };

    /// Whether scene `index` belongs to this shard.
    pub fn owns(&self, index: u64) -> bool {
        index % self.n == self.k
    }

    /// The shard a scheduler gives this process: Slurm array tasks
    /// (`SLURM_ARRAY_TASK_ID` of `SLURM_ARRAY_TASK_COUNT`, relative to `SLURM_ARRAY_TASK_MIN`)
    /// or a Kubernetes Indexed Job (`JOB_COMPLETION_INDEX` of `count`, which Kubernetes does not
    /// put in the environment, so the job passes it). `None` outside a scheduler.
    pub fn from_env(
        get: impl Fn(&str) -> Option<String>,
        count: Option<u64>,
    ) -> Result<Option<Shard>, DatasetError> {
        let num =
            |name: &str| -> Result<Option<u64>, DatasetError> {
                match get(name) {
                    None => Ok(None),
                    Some(v) => v.trim().parse().map(Some).map_err(|_| {
                        DatasetError::ShardEnv(format!("{name}={v}: not a whole number"))
                    }),
                }
            };
        if let Some(id) = num("SLURM_ARRAY_TASK_ID")? {
            let min = num("SLURM_ARRAY_TASK_MIN")?.unwrap_or(0);
            let n = match count {
                Some(n) => n,
                None => num("SLURM_ARRAY_TASK_COUNT")?.ok_or_else(|| {
                    DatasetError::ShardEnv(
                        "SLURM_ARRAY_TASK_ID is set without SLURM_ARRAY_TASK_COUNT; give the shard count (--shards N)".into(),
                    )
                })?,
            };
            return Self::new(id.checked_sub(min).unwrap_or(u64::MAX), n).map(Some);
        }
        if let Some(k) = num("JOB_COMPLETION_INDEX")? {
            let n = count.ok_or_else(|| {
                DatasetError::ShardEnv(format!(
                    "JOB_COMPLETION_INDEX={k} is set, but not the shard count: Kubernetes does not put it in the environment, so give it (--shards N)"
                ))
            })?;
            return Self::new(k, n).map(Some);
        }
        Ok(None)
    }

    /// The shard of a run: `shard` (`K/N`, the `--shard` flag) when given, else the
    /// scheduler's ([`Shard::from_env`]) with `count` (`--shards`), else all scenes. Both, or
    /// a count without a scheduler's index, are errors: either would run other scenes than
    /// the user meant (the count would be silently ignored).
    pub fn resolve(
        shard: Option<&str>,
        count: Option<u64>,
        get: impl Fn(&str) -> Option<String>,
    ) -> Result<Shard, DatasetError> {
        match (shard, count) {
            (Some(s), Some(n)) => Err(DatasetError::ShardEnv(format!(
                "shard {s} and shard count {n}: give one (the count is for a scheduler's index)"
            ))),
            (Some(s), None) => s.parse(),
            (None, count) => match (Self::from_env(get, count)?, count) {
                (Some(s), _) => Ok(s),
                (None, Some(n)) => Err(DatasetError::ShardEnv(format!(
                    "shard count {n} without a scheduler's index (SLURM_ARRAY_TASK_ID or JOB_COMPLETION_INDEX); \
                     for one shard by hand give shard K/N"
                ))),
                (None, None) => Ok(Shard::ALL),
            },
        }
    }

    fn new(k: u64, n: u64) -> Result<Shard, DatasetError> {
        if n == 0 || k >= n {
            return Err(DatasetError::BadShard(format!("{k}/{n}")));
        }
        Ok(Shard { k, n })
    }
}

impl FromStr for Shard {
    type Err = DatasetError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let bad = || DatasetError::BadShard(s.to_string());
        let (k, n) = s.split_once('/').ok_or_else(bad)?;
        let k = k.trim().parse().map_err(|_| bad())?;
        let n = n.trim().parse().map_err(|_| bad())?;
        Shard::new(k, n).map_err(|_| bad())
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.k, self.n)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::HashMap;

    #[test]
    fn shards_partition_the_plan() {
        let shards: Vec<Shard> = (0..3).map(|k| format!("{k}/3").parse().unwrap()).collect();
        for i in 0..30 {
            assert_eq!(shards.iter().filter(|s| s.owns(i)).count(), 1);
        }
        for bad in ["3/3", "1", "a/2", "0/0", "-1/2"] {
            assert!(bad.parse::<Shard>().is_err(), "{bad}");
        }
    }

    #[test]
    fn scheduler_environments_give_the_shard() {
        let env = |pairs: &[(&str, &str)]| {
            let m: HashMap<String, String> = pairs
                .iter()
                .map(|(k, v)| (k.to_string(), v.to_string()))
                .collect();
            move |k: &str| m.get(k).cloned()
        };
        let s = Shard::from_env(
            env(&[
                ("SLURM_ARRAY_TASK_ID", "2"),
                ("SLURM_ARRAY_TASK_COUNT", "4"),
            ]),
            None,
        );
        assert_eq!(s.unwrap(), Some(Shard { k: 2, n: 4 }));
        let s = Shard::from_env(
            env(&[
                ("SLURM_ARRAY_TASK_ID", "5"),
                ("SLURM_ARRAY_TASK_MIN", "4"),
                ("SLURM_ARRAY_TASK_COUNT", "4"),
            ]),
            None,
        );
        assert_eq!(s.unwrap(), Some(Shard { k: 1, n: 4 }));
        let s = Shard::from_env(env(&[("JOB_COMPLETION_INDEX", "1")]), Some(3));
        assert_eq!(s.unwrap(), Some(Shard { k: 1, n: 3 }));
        assert!(Shard::from_env(env(&[("JOB_COMPLETION_INDEX", "1")]), None).is_err());
        assert_eq!(Shard::from_env(env(&[]), None).unwrap(), None);
        // The flag, the scheduler, or all; a count that nothing would use is refused.
        let r = |shard, count, pairs: &[(&str, &str)]| Shard::resolve(shard, count, env(pairs));
        assert_eq!(r(Some("1/2"), None, &[]).unwrap(), Shard { k: 1, n: 2 });
        assert_eq!(r(None, None, &[]).unwrap(), Shard::ALL);
        assert_eq!(
            r(None, Some(3), &[("JOB_COMPLETION_INDEX", "2")]).unwrap(),
            Shard { k: 2, n: 3 }
        );
        let e = r(Some("1/2"), Some(4), &[]).unwrap_err().to_string();
        assert!(e.contains("1/2") && e.contains("4"), "{e}");
        let e = r(None, Some(4), &[]).unwrap_err().to_string();
        assert!(e.contains("JOB_COMPLETION_INDEX"), "{e}");
    }
}
