//! How ranks talk: the few operations the distributed renderer needs, over MPI (`mpi.rs`, with
//! the `mpi` feature) or over threads in one process ([`Threads`], for tests and for machines
//! without MPI).

use std::sync::mpsc::{channel, Receiver, Sender};

/// Point-to-point messages between ranks, in order per pair.
pub trait Comm {
    fn rank(&self) -> usize;
    fn size(&self) -> usize;
    /// Sends `data` to rank `to` without waiting for it to be received.
    fn send(&self, to: usize, data: &[u8]) -> Result<(), String>;
    /// The next message from rank `from`.
    fn recv(&self, from: usize) -> Result<Vec<u8>, String>;
    /// Sends to `to` while receiving from `from` (neither waits for the other).
    fn exchange(&self, to: usize, data: &[u8], from: usize) -> Result<Vec<u8>, String> {
        self.send(to, data)?;
        self.recv(from)
    }
    /// The element-wise maximum of `v` over the ranks, on every rank.
    fn all_max(&self, v: &[f64]) -> Result<Vec<f64>, String> {
        let bytes = |v: &[f64]| bytemuck::cast_slice::<f64, u8>(v).to_vec();
        if self.rank() == 0 {
            let mut m = v.to_vec();
            for q in 1..self.size() {
                let other: Vec<f64> = bytemuck::pod_collect_to_vec(&self.recv(q)?);
                if other.len() != m.len() {
                    return Err(format!(
                        "rank {q} reduced {} numbers, expected {}",
                        other.len(),
                        m.len()
                    ));
                }
                m.iter_mut().zip(other).for_each(|(a, b)| *a = a.max(b));
            }
            for q in 1..self.size() {
                self.send(q, &bytes(&m))?;
            }
            Ok(m)
        } else {
            self.send(0, &bytes(v))?;
            Ok(bytemuck::pod_collect_to_vec(&self.recv(0)?))
        }
    }
}

/// Ranks as threads of one process, talking over channels.
pub struct Threads {
    rank: usize,
    to: Vec<Sender<Vec<u8>>>,
    from: Vec<Receiver<Vec<u8>>>,
}

impl Threads {
    /// Runs `f` on `n` ranks, one thread each, and returns their results by rank.
    pub fn run<T: Send>(n: usize, f: impl Fn(&Threads) -> T + Sync) -> Vec<T> {
        // senders[a][b] sends from a to b; receivers[b][a] receives it.
        let mut senders: Vec<Vec<Sender<Vec<u8>>>> = (0..n).map(|_| Vec::new()).collect();
        let mut receivers: Vec<Vec<Option<Receiver<Vec<u8>>>>> =
            (0..n).map(|_| (0..n).map(|_| None).collect()).collect();
        for (a, row) in senders.iter_mut().enumerate() {
            for rx_row in receivers.iter_mut() {
                let (tx, rx) = channel();
                row.push(tx);
                rx_row[a] = Some(rx);
            }
        }
        let comms: Vec<Threads> = senders
            .into_iter()
            .zip(receivers)
            .enumerate()
            .map(|(rank, (to, from))| Threads {
                rank,
                to,
                from: from.into_iter().map(|r| r.expect("every pair has a channel")).collect(),
            })
            .collect();
        std::thread::scope(|s| {
            let f = &f;
            let handles: Vec<_> = comms.into_iter().map(|c| s.spawn(move || f(&c))).collect();
            handles
                .into_iter()
                .map(|h| h.join().expect("a rank's thread panicked"))
                .collect()
        })
    }
}

impl Comm for Threads {
    fn rank(&self) -> usize {
        self.rank
    }

    fn size(&self) -> usize {
        self.to.len()
    }

    fn send(&self, to: usize, data: &[u8]) -> Result<(), String> {
        self.to[to]
            .send(data.to_vec())
            .map_err(|_| format!("rank {to} is gone"))
    }

    fn recv(&self, from: usize) -> Result<Vec<u8>, String> {
        self.from[from]
            .recv()
            .map_err(|_| format!("rank {from} ended without sending"))
    }
}
