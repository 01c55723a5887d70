//! A set of radio ids held inline, for fixes and reports that must not allocate.

/// Distinct radio ids, at most one team's worth (ids are 1..=15), in the order they
/// were added; held inline, so a fix allocates nothing.
#[derive(Clone, Copy, PartialEq, Eq, Default)]
pub struct TeamIds {
    ids: [u8; TeamIds::CAPACITY],
    len: u8,
}

impl TeamIds {
    pub const CAPACITY: usize = 15;

    /// Adds `id` unless it is there already or the set is full; whether it was added.
    pub fn insert(&mut self, id: u8) -> bool {
        if self.contains(id) || usize::from(self.len) == Self::CAPACITY {
            return false;
        }
        self.ids[usize::from(self.len)] = id;
        self.len += 1;
        true
    }

    pub fn contains(&self, id: u8) -> bool {
        self.as_slice().contains(&id)
    }

    pub fn as_slice(&self) -> &[u8] {
        &self.ids[..usize::from(self.len)]
    }
}

impl std::fmt::Debug for TeamIds {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_list().entries(self.as_slice()).finish()
    }
}

/// Written as the list of ids.
impl serde::Serialize for TeamIds {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        serializer.collect_seq(self.as_slice())
    }
}

/// Read from a list of at most [`TeamIds::CAPACITY`] ids (repeats kept once).
impl<'de> serde::Deserialize<'de> for TeamIds {
    fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        let ids = Vec::<u8>::deserialize(deserializer)?;
        if ids.len() > TeamIds::CAPACITY {
            return Err(serde::de::Error::invalid_length(
                ids.len(),
                &"at most 15 radio ids",
            ));
        }
        let mut set = TeamIds::default();
        for id in ids {
            set.insert(id);
        }
        Ok(set)
    }
}
