//! The order in which parallel jobs of one study take its cases. A case that finds no
//! installed state prepares and installs its specimen, and one that finds no seated state
//! seats its rod; the checkpoints they leave serve the rest. So a case waits while another
//! job is making a state it needs, and the long work (a new specimen) is started first,
//! which keeps the jobs busy to the end.

/// A state shared by several cases: free (nobody has made it), being made, or made.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum State {
    Free,
    Busy,
    Done,
}

/// Which case a free job takes next.
#[derive(Debug)]
pub struct Schedule {
    /// Per case: its specimen and its seating group (cases that share a seated state).
    keys: Vec<(usize, usize)>,
    specimens: Vec<State>,
    groups: Vec<State>,
    taken: Vec<bool>,
}

impl Schedule {
    /// `keys[i]` = (specimen, seating group) of case i, both dense indices from 0.
    pub fn new(keys: Vec<(usize, usize)>) -> Self {
        let n_spec = keys.iter().map(|k| k.0 + 1).max().unwrap_or(0);
        let n_group = keys.iter().map(|k| k.1 + 1).max().unwrap_or(0);
        Schedule {
            taken: vec![false; keys.len()],
            keys,
            specimens: vec![State::Free; n_spec],
            groups: vec![State::Free; n_group],
        }
    }

    /// Case `i`'s installed state (and, with it, its seated state where `seated`) is already
    /// in the checkpoint folder: no case has to make it first, so every case it serves may
    /// start at once. A seated state without its installed state counts for nothing.
    pub fn found(&mut self, i: usize, installed: bool, seated: bool) {
        let (sp, g) = self.keys[i];
        if installed {
            self.specimens[sp] = State::Done;
            if seated {
                self.groups[g] = State::Done;
            }
        }
    }

    /// The next case to start, marking the states it will make as busy; None when every
    /// remaining case waits for a state another job is making (or none remains).
    pub fn start_next(&mut self) -> Option<usize> {
        let free = |i: usize, s: &Self| !s.taken[i];
        let rank = |i: usize, s: &Self| {
            let (sp, g) = s.keys[i];
            match (s.specimens[sp], s.groups[g]) {
                // A new specimen first: the longest work.
                (State::Free, State::Free) => Some(0),
                // Then a new seating on a made specimen, then a blow from a seated state.
                (State::Done, State::Free) => Some(1),
                (State::Done, State::Done) => Some(2),
                _ => None,
            }
        };
        let pick = (0..self.keys.len())
            .filter(|&i| free(i, self))
            .filter_map(|i| rank(i, self).map(|r| (r, i)))
            .min()?
            .1;
        self.taken[pick] = true;
        let (sp, g) = self.keys[pick];
        if self.specimens[sp] == State::Free {
            self.specimens[sp] = State::Busy;
        }
        if self.groups[g] == State::Free {
            self.groups[g] = State::Busy;
        }
        Some(pick)
    }

    /// Case `i` finished: the states it made serve the others.
    pub fn finish(&mut self, i: usize) {
        let (sp, g) = self.keys[i];
        self.specimens[sp] = State::Done;
        self.groups[g] = State::Done;
    }

    /// Every case has been started.
    pub fn all_taken(&self) -> bool {
        self.taken.iter().all(|&t| t)
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    /// Two seeds, two rod lengths, two η_d each: 8 cases, 4 seating groups.
    fn study() -> Schedule {
        let mut keys = Vec::new();
        for sp in 0..2 {
            for l in 0..2 {
                for _eta in 0..2 {
                    keys.push((sp, sp * 2 + l));
                }
            }
        }
        Schedule::new(keys)
    }

    #[test]
    fn new_specimens_first_and_no_state_made_twice() {
        let mut s = study();
        // Two jobs: one prepares each specimen; nothing else can start yet.
        let a = s.start_next().unwrap();
        let b = s.start_next().unwrap();
        assert_ne!(s.keys[a].0, s.keys[b].0);
        assert_eq!(s.start_next(), None);
        // Specimen 0 made (and its first group seated): the other length's seating comes
        // before a second blow from the seated state.
        s.finish(a);
        let c = s.start_next().unwrap();
        assert_eq!(s.keys[c].0, s.keys[a].0);
        assert_ne!(s.keys[c].1, s.keys[a].1);
        let d = s.start_next().unwrap();
        assert_eq!(s.keys[d].1, s.keys[a].1);
        // Run everything out: each state was made by exactly one case, before any use.
        let mut running = vec![b, c, d];
        let mut made_by: Vec<Option<usize>> = vec![None; 4];
        for &i in &[a, b, c, d] {
            made_by[s.keys[i].1].get_or_insert(i);
        }
        while !s.all_taken() || !running.is_empty() {
            let i = running.remove(0);
            s.finish(i);
            while let Some(j) = s.start_next() {
                let g = s.keys[j].1;
                assert!(made_by[g].is_none() || s.groups[g] == State::Done);
                made_by[g].get_or_insert(j);
                running.push(j);
            }
        }
        assert!(s.all_taken());
        assert!(made_by.iter().all(Option::is_some));
    }

    #[test]
    fn states_found_in_the_folder_let_their_cases_start_together() {
        let mut s = study();
        // Specimen 0 with both its seated states is on disk; specimen 1 is installed but
        // not seated.
        for i in 0..4 {
            s.found(i, true, true);
        }
        s.found(4, true, false);
        // The two new seatings on specimen 1 first (no specimen to wait for), then the four
        // cases from specimen 0's seated states, all at once; specimen 1's other cases wait
        // for their seatings.
        let a = s.start_next().unwrap();
        let b = s.start_next().unwrap();
        assert_eq!((s.keys[a], s.keys[b]), ((1, 2), (1, 3)));
        let more: Vec<_> = std::iter::from_fn(|| s.start_next()).collect();
        assert_eq!(more.len(), 4);
        assert!(more.iter().all(|&i| s.keys[i].0 == 0));
        // Without the finds, only the two specimens could start.
        let mut fresh = study();
        assert_eq!(std::iter::from_fn(|| fresh.start_next()).count(), 2);
        // A seated state found without its installed state is not taken as made.
        let mut t = study();
        t.found(0, false, true);
        assert_eq!((t.specimens[0], t.groups[0]), (State::Free, State::Free));
    }
}
