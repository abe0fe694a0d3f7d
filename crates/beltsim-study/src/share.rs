//! Shares of a study: share `index` of `count` holds the runs with `id % count == index`, so
//! that every point's seeds spread over the shares (a Slurm job array's tasks take similar time).

use serde::{Deserialize, Serialize};

/// One share of a study's runs: those with `id % count == index`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Share {
    /// Index of the share, `0 <= index < count` (the Slurm array task id).
    pub index: u32,
    /// Number of shares the study is split into.
    pub count: u32,
}

impl Share {
    /// Parse `INDEX/COUNT` (e.g. `1/4`).
    pub fn parse(text: &str) -> Result<Share, String> {
        let bad = || format!("--share: expected INDEX/COUNT with INDEX < COUNT, got `{text}`");
        let (i, n) = text.split_once('/').ok_or_else(bad)?;
        let index: u32 = i.trim().parse().map_err(|_| bad())?;
        let count: u32 = n.trim().parse().map_err(|_| bad())?;
        if count == 0 || index >= count {
            return Err(bad());
        }
        Ok(Share { index, count })
    }

    /// Whether run `id` belongs to this share.
    pub fn contains(&self, id: u32) -> bool {
        id % self.count == self.index
    }
}

impl std::fmt::Display for Share {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

/// Whether run `id` is part of what an invocation with `share` runs (all runs without a share).
pub fn in_share(share: Option<Share>, id: u32) -> bool {
    share.is_none_or(|s| s.contains(id))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shares_parse_and_partition_the_runs() {
        assert_eq!(Share::parse("1/4"), Ok(Share { index: 1, count: 4 }));
        for bad in ["4/4", "1", "a/2", "0/0", "-1/3"] {
            let e = Share::parse(bad).expect_err(bad);
            assert!(e.contains(bad), "{e}");
        }
        let shares: Vec<Share> = (0..3).map(|index| Share { index, count: 3 }).collect();
        for id in 0..20u32 {
            assert_eq!(shares.iter().filter(|s| s.contains(id)).count(), 1);
        }
        assert!(in_share(None, 7));
        assert_eq!(Share { index: 2, count: 5 }.to_string(), "2/5");
    }
}
