//! The split of a stimulus set between machines ([`Shard`]) and a bake's scope.

use std::path::Path;

/// One of `count` parts of a stimulus set, for baking on several machines at once: a stimulus
/// belongs to shard `index` (0-based) when the first 64 bits of its content key, modulo
/// `count`, equal `index`. The assignment depends on nothing but the content key, so every
/// machine agrees on it without talking to the others, and a stimulus keeps its shard until
/// its content changes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    pub index: u32,
    pub count: u32,
}

impl Shard {
    /// The whole set (one shard).
    pub const ALL: Shard = Shard { index: 0, count: 1 };

    /// Parses `K/N` (1 ≤ K ≤ N, K 1-based as in a job array's task number).
    pub fn parse(text: &str) -> Result<Shard, String> {
        let bad = || format!("shard {text:?}: expected K/N with 1 ≤ K ≤ N, e.g. 2/8");
        let (k, n) = text.split_once('/').ok_or_else(bad)?;
        let k: u32 = k.trim().parse().map_err(|_| bad())?;
        let n: u32 = n.trim().parse().map_err(|_| bad())?;
        if k == 0 || n == 0 || k > n {
            return Err(bad());
        }
        Ok(Shard {
            index: k - 1,
            count: n,
        })
    }

    /// Whether the stimulus with this content key (hex SHA-256) is this shard's.
    pub fn owns(&self, content_key: &str) -> bool {
        if self.count <= 1 {
            return true;
        }
        let head = content_key.get(..16).unwrap_or(content_key);
        let value = u64::from_str_radix(head, 16).unwrap_or(0);
        value % u64::from(self.count) == u64::from(self.index)
    }
}

/// Which part of a set a bake makes and where it may take finished stimuli from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BakeScope<'a> {
    pub shard: Shard,
    /// Shared cache of finished stimuli by content key (`CACHE/<key>/`).
    pub cache: Option<&'a Path>,
}

impl BakeScope<'_> {
    /// The whole set, no cache.
    pub const WHOLE: BakeScope<'static> = BakeScope {
        shard: Shard::ALL,
        cache: None,
    };
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index + 1, self.count)
    }
}
