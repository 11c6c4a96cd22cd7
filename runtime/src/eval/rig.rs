//! The joints a metric needs, found by role in a skeleton.

/// The skeleton the metrics need: parents (−1 for the root), mirror map, and joints by role,
/// found by name (case-insensitive): feet (`foot`, `toe`, `ankle`), ankles (`foot`, `ankle`),
/// hands (`hand`), the neck (`neck`), and the hips (the first left/right pair among the
/// root's children).
pub struct Rig<'a> {
    pub parents: &'a [i64],
    pub mirror: &'a [usize],
    pub feet: Vec<usize>,
    pub ankles: Vec<usize>,
    pub hands: Vec<usize>,
    pub neck: Option<usize>,
    pub hips: Option<[usize; 2]>,
    /// Each joint's rest distance from its parent, metres (the root's 0), when known
    /// ([`Rig::with_rest`]); empty otherwise.
    pub rest: Vec<f64>,
}

impl<'a> Rig<'a> {
    pub fn new(parents: &'a [i64], mirror: &'a [usize], names: &[String]) -> Rig<'a> {
        let lower: Vec<String> = names.iter().map(|n| n.to_ascii_lowercase()).collect();
        let having = |keys: &[&str]| -> Vec<usize> {
            (0..lower.len()).filter(|&j| keys.iter().any(|k| lower[j].contains(k))).collect()
        };
        let hips = (0..parents.len()).find(|&j| parents[j] == 0 && mirror.get(j).is_some_and(|&m| m != j));
        Rig {
            parents,
            mirror,
            feet: having(&["foot", "toe", "ankle"]),
            ankles: having(&["foot", "ankle"]),
            hands: having(&["hand"]),
            neck: lower.iter().position(|n| n.contains("neck")),
            hips: hips.map(|j| [j, mirror[j]]),
            rest: Vec::new(),
        }
    }

    /// The rig with its bones' rest lengths, the norms of the skeleton's rest offsets (ignored
    /// unless one per joint).
    pub fn with_rest(mut self, offsets: &[[f64; 3]]) -> Rig<'a> {
        if offsets.len() == self.parents.len() {
            self.rest = offsets.iter().map(|o| (o[0] * o[0] + o[1] * o[1] + o[2] * o[2]).sqrt()).collect();
        }
        self
    }
}
