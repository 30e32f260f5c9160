//! Sort-last compositing of the ranks' partial images: radix-k (Peterka et al. 2009), which is
//! binary swap (Ma et al. 1994) where every radix is 2. In round i the ranks that differ only in
//! digit dᵢ form a group of k = radices[i]; each splits the rows it holds into k pieces, sends
//! piece j to the member with digit j and receives its own piece from every member, and
//! composites the k layers in the group's front-to-back order. After the last round each rank
//! holds 1/N of the image, gathered at rank 0. Each rank sends A(1 − 1/N) bytes over the rounds
//! for an image of A bytes (the pieces it gives away), plus its final strip to rank 0.

use super::kd::{piece, Decomposition};
use super::Comm;
use crate::render::cpu::partial_op;
use crate::render::params::OpticalModel;

/// A partial pixel as it travels: 16 bytes.
pub type Px = [f32; 4];

/// What compositing measured on one rank.
#[derive(Clone, Copy, Debug, Default)]
pub struct Traffic {
    /// Bytes this rank sent in the compositing rounds.
    pub round_bytes: u64,
    /// Bytes it sent to rank 0 with its strip.
    pub gather_bytes: u64,
    pub rounds_s: f64,
    pub gather_s: f64,
}

fn to_bytes(p: &[Px]) -> &[u8] {
    bytemuck::cast_slice(p)
}

fn from_bytes(b: &[u8], what: &str) -> Result<Vec<Px>, String> {
    if b.len() % std::mem::size_of::<Px>() != 0 {
        return Err(format!("{what}: {} bytes is not a whole number of pixels", b.len()));
    }
    Ok(bytemuck::pod_collect_to_vec(b))
}

#[inline]
fn op(model: OpticalModel, front: Px, back: Px) -> Px {
    partial_op(model, front.map(f64::from), back.map(f64::from)).map(|x| x as f32)
}

/// Composites this rank's partial image `mine` (`width × height`, rows top first) with the other
/// ranks'; `order(i)` gives the front-to-back order of round i's group, by digit. Returns, on
/// rank 0, the whole composited image, and on every rank what it sent.
pub fn composite(
    comm: &dyn Comm,
    dec: &Decomposition,
    model: OpticalModel,
    order: impl Fn(usize) -> Vec<usize>,
    width: usize,
    height: usize,
    mine: Vec<Px>,
) -> Result<(Option<Vec<Px>>, Traffic), String> {
    let r = comm.rank();
    let mut traffic = Traffic::default();
    let t0 = std::time::Instant::now();
    let mut rows = 0..height;
    let mut held = mine;
    for i in 0..dec.radices.len() {
        let k = dec.radices[i];
        let me = dec.digit(r, i);
        let pieces: Vec<_> = (0..k).map(|j| piece(rows.clone(), k, j)).collect();
        let slice = |p: &std::ops::Range<usize>| ((p.start - rows.start) * width, (p.end - rows.start) * width);
        let mut layers: Vec<Option<Vec<Px>>> = vec![None; k];
        let (a, b) = slice(&pieces[me]);
        layers[me] = Some(held[a..b].to_vec());
        for s in 1..k {
            let (to, from) = ((me + s) % k, (me + k - s) % k);
            let (a, b) = slice(&pieces[to]);
            let got = comm.exchange(
                dec.with_digit(r, i, to),
                to_bytes(&held[a..b]),
                dec.with_digit(r, i, from),
            )?;
            traffic.round_bytes += ((b - a) * std::mem::size_of::<Px>()) as u64;
            let got = from_bytes(&got, "compositing")?;
            if got.len() != (pieces[me].end - pieces[me].start) * width {
                return Err(format!(
                    "compositing round {i}: rank {} sent {} pixels, expected {}",
                    dec.with_digit(r, i, from),
                    got.len(),
                    (pieces[me].end - pieces[me].start) * width
                ));
            }
            layers[from] = Some(got);
        }
        let ord = order(i);
        let mut it = ord.into_iter();
        let first = it.next().unwrap_or(me);
        let mut acc = layers[first].take().unwrap_or_default();
        for j in it {
            let back = layers[j].take().unwrap_or_default();
            acc.iter_mut().zip(back).for_each(|(f, b)| *f = op(model, *f, b));
        }
        held = acc;
        rows = pieces[me].clone();
    }
    traffic.rounds_s = t0.elapsed().as_secs_f64();
    let t1 = std::time::Instant::now();
    let image = if r == 0 {
        let mut image = vec![[0f32; 4]; width * height];
        image[rows.start * width..rows.end * width].copy_from_slice(&held);
        for q in 1..comm.size() {
            let strip = dec.final_rows(q, height);
            let got = from_bytes(&comm.recv(q)?, "gathering")?;
            if got.len() != (strip.end - strip.start) * width {
                return Err(format!(
                    "gathering: rank {q} sent {} pixels, expected {}",
                    got.len(),
                    (strip.end - strip.start) * width
                ));
            }
            image[strip.start * width..strip.end * width].copy_from_slice(&got);
        }
        Some(image)
    } else {
        comm.send(0, to_bytes(&held))?;
        traffic.gather_bytes = (held.len() * std::mem::size_of::<Px>()) as u64;
        None
    };
    traffic.gather_s = t1.elapsed().as_secs_f64();
    Ok((image, traffic))
}
