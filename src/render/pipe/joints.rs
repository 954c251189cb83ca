//! The joints: the hash table of joint keys and, per slot, what persists
//! across batches (N_j and the sum of D; per level d >= 1 the sums S_d and
//! P_d) and what each batch recomputes (two levels of values, the batch's
//! record ranges and runs). A graph of all samples, swept level by level
//! from zero, needs the sums of one level at a time: its joints keep one
//! S and P for every level (`summed_levels` 1), unless batches swept one by
//! one add to each level's. The table grows by rehashing into a larger one.

use super::graph::Segment;
use super::kernels::Kernels;
use super::MAX_PROBE;
use crate::gpu::{Buffer, Gpu};
use crate::render::contract::{
    HashParams, KEY_KIND_SHIFT, KEY_TAG, STATUS_JOINTS, STATUS_LONGEST_PROBE, STATUS_TABLE_FULL, STATUS_WORDS,
};
use crate::render::kernels::KernelSource;
use anyhow::{bail, Result};

/// What one slot holds: (array, bytes per slot, copies) for `levels` levels
/// with the sums of `summed` of them (levels - 1, or 1 for a whole graph).
/// `Joints::new` allocates from this table and the memory budget sums it.
fn slot_arrays(levels: u32, summed: u32) -> [(&'static str, u64, u32); 7] {
    let above_zero = levels.saturating_sub(1).min(summed);
    [
        ("the joint table", 8, 1),
        ("the joints' sums", 16, 1),
        ("the joints' per-level sums", 16, above_zero),
        ("the joints' path counts", 4, above_zero),
        ("the joint values", 16, 2),
        ("the joints' record ranges", 8, 1),
        ("the batch's runs", 16, 1),
    ]
}

pub(super) struct Joints {
    pub slots: u64,
    pub table: Buffer,
    /// Per slot: (sum of D, N_j bits).
    pub joint_d: Buffer,
    /// Per level d >= 1: S_d with the unknown records' count, and P_d
    /// (level d in entry (d - 1) % len: one entry for a whole graph).
    pub joint_s: Vec<Buffer>,
    pub joint_p: Vec<Buffer>,
    /// Two levels of values: level d is `values[d % 2]`.
    pub values: [Buffer; 2],
    pub ranges: Buffer,
    /// The batch's runs, one per joint it has records of (at most one a slot).
    pub runs: Buffer,
}

impl Joints {
    /// Device bytes per slot for `levels` levels, `summed` of them with sums.
    pub fn bytes_per_slot(levels: u32, summed: u32) -> u64 {
        slot_arrays(levels, summed).iter().map(|(_, bytes, copies)| bytes * *copies as u64).sum()
    }

    pub fn new(gpu: &Gpu, slots: u64, levels: u32, summed: u32) -> Result<Joints> {
        let arrays = slot_arrays(levels, summed);
        let make = |i: usize| -> Result<Vec<Buffer>> {
            let (what, bytes, copies) = arrays[i];
            (0..copies).map(|_| gpu.buffer(slots * bytes, what)).collect()
        };
        let one = |i: usize| -> Result<Buffer> { Ok(make(i)?.remove(0)) };
        let mut values = make(4)?;
        Ok(Joints {
            slots,
            table: one(0)?,
            joint_d: one(1)?,
            joint_s: make(2)?,
            joint_p: make(3)?,
            values: [values.remove(0), values.remove(0)],
            ranges: one(5)?,
            runs: one(6)?,
        })
    }

    /// Sums of every level of `levels` from here on (before a whole graph's
    /// last sweep, for batches swept one by one after it).
    pub fn sum_every_level(&mut self, gpu: &Gpu, levels: u32) -> Result<()> {
        let [_, _, (what_s, bytes_s, n), (what_p, bytes_p, _), ..] = slot_arrays(levels, levels);
        while self.joint_s.len() < n as usize {
            self.joint_s.push(gpu.buffer(self.slots * bytes_s, what_s)?);
            self.joint_p.push(gpu.buffer(self.slots * bytes_p, what_p)?);
        }
        Ok(())
    }

    /// Rehashes every key into a table of `slots` slots and moves each
    /// joint's persistent sums along, and renames the slots that the
    /// graph's `segments` name, in one submission.
    pub fn grow(
        &mut self,
        gpu: &Gpu,
        kernels: &Kernels,
        slots: u64,
        levels: u32,
        segments: &[Segment],
    ) -> Result<crate::gpu::PassTimes> {
        let mut next = Joints::new(gpu, slots, levels, self.joint_s.len() as u32)?;
        let map = gpu.buffer(self.slots * 4, "the table's rehash map")?;
        let status = gpu.readback_buffer(STATUS_WORDS as u64 * 4, "the pipe-casting counters")?;
        let params = HashParams { count: self.slots as u32, mask: (slots - 1) as u32, max_probe: MAX_PROBE };
        let n = self.slots as u32;
        let times = gpu.record(|r| {
            r.pass("grow");
            let keys = [("keys", &self.table), ("table", &next.table), ("slots", &map), ("status", &status)];
            r.dispatch(&kernels.insert, &keys, &params, n)?;
            let vec4s = std::iter::once((&self.joint_d, &next.joint_d)).chain(self.joint_s.iter().zip(&next.joint_s));
            for (from, to) in vec4s {
                r.dispatch(&kernels.move_vec4, &[("slots", &map), ("move_src", from), ("move_dst", to)], &params, n)?;
            }
            for (from, to) in self.joint_p.iter().zip(&next.joint_p) {
                let b = [("slots", &map), ("move_scalar_src", from), ("move_scalar_dst", to)];
                r.dispatch(&kernels.move_scalar, &b, &params, n)?;
            }
            for seg in segments {
                let renames = [
                    (&kernels.remap_edges, "remap", &seg.sorted_edges, seg.records),
                    (&kernels.remap_runs, "remap_pairs", &seg.run_list, seg.runs),
                ];
                for (kernel, name, words, count) in renames {
                    let p = HashParams { count, ..params };
                    r.dispatch(kernel, &[("slots", &map), (name, words)], &p, count)?;
                }
            }
            Ok(())
        })?;
        if gpu.download_as::<u32>(&status)?[STATUS_TABLE_FULL as usize] > 0 {
            bail!("internal error: a joint table of {slots} slots could not take {} slots' keys", self.slots);
        }
        std::mem::swap(self, &mut next);
        Ok(times)
    }
}

/// A joint key as the table stores it (lib/hash.wgsl): two words of 31
/// bits, each with `KEY_TAG` set; [0, 0] is no key.
pub type Key = [u32; 2];

/// The stored key of a 62-bit key number (its high 31 bits, its low 31).
pub fn tagged_key(key: u64) -> Key {
    assert!(key < 1 << 62, "joint keys have 62 bits");
    [(key >> 31) as u32 | KEY_TAG, (key as u32 & !KEY_TAG) | KEY_TAG]
}

/// The key of a grid cell: the CPU model of `cell_key` in lib/hash.wgsl
/// (coordinates below MAX_GRID, bucket below 8, level below 16, kind one
/// of the KEY_KIND_* values).
pub fn cell_key(kind: u32, level: u32, cell: [u32; 3], bucket: u32) -> Key {
    let high = (kind << KEY_KIND_SHIFT) | (level << 12) | cell[0];
    let low = (bucket << 24) | (cell[1] << 12) | cell[2];
    [high | KEY_TAG, low | KEY_TAG]
}

/// What inserting a list of keys into an empty table left (`insert_keys`).
pub struct Insertion {
    /// The slot of each key (`NO_SLOT` for no key or a full table).
    pub slots: Vec<u32>,
    /// The table afterwards, per slot ([0, 0] = empty).
    pub table: Vec<Key>,
    /// Keys that found no slot, distinct keys inserted, longest probe.
    pub full: u32,
    pub inserted: u32,
    pub longest_probe: u32,
}

/// Inserts `keys` ([0, 0] = none) into an empty joint table of `slots`
/// slots (a power of two) with the renderer's hash kernel, all keys at
/// once: the tests' view of the table under contention.
pub fn insert_keys(gpu: &Gpu, keys: &[Key], slots: u32) -> Result<Insertion> {
    if !slots.is_power_of_two() {
        bail!("a joint table has a power-of-two size, not {slots}");
    }
    let kernel = gpu.kernel(&KernelSource::PipeHash.compile("insert", &[])?)?;
    let input = gpu.buffer_with(keys, "the keys")?;
    let table = gpu.buffer(slots as u64 * 8, "the joint table")?;
    let out = gpu.readback_buffer(keys.len() as u64 * 4, "the slots")?;
    let status = gpu.readback_buffer(STATUS_WORDS as u64 * 4, "the pipe-casting counters")?;
    let params = HashParams { count: keys.len() as u32, mask: slots - 1, max_probe: MAX_PROBE.min(slots) };
    let bindings = [("keys", &input), ("table", &table), ("slots", &out), ("status", &status)];
    gpu.dispatch(&kernel, &bindings, &params, params.count)?;
    let s: Vec<u32> = gpu.download_as(&status)?;
    let mut slots_out: Vec<u32> = gpu.download_as(&out)?;
    slots_out.truncate(keys.len());
    let words: Vec<u32> = gpu.download_as(&table)?;
    Ok(Insertion {
        slots: slots_out,
        table: words.chunks_exact(2).map(|w| [w[0], w[1]]).collect(),
        full: s[STATUS_TABLE_FULL as usize],
        inserted: s[STATUS_JOINTS as usize],
        longest_probe: s[STATUS_LONGEST_PROBE as usize],
    })
}

/// The keys the GPU's `cell_key` packs for `cells` (x, y, z, kind << 8 |
/// level << 4 | bucket): the key-packing test's view of the kernel.
pub fn pack_cell_keys(gpu: &Gpu, cells: &[[u32; 4]]) -> Result<Vec<Key>> {
    let kernel = gpu.kernel(&KernelSource::PipeHash.compile("pack", &[])?)?;
    let input = gpu.buffer_with(cells, "the cells")?;
    let out = gpu.readback_buffer(cells.len() as u64 * 8, "the keys")?;
    let params = HashParams { count: cells.len() as u32, mask: 0, max_probe: 0 };
    gpu.dispatch(&kernel, &[("cells", &input), ("keys", &out)], &params, params.count)?;
    let words: Vec<u32> = gpu.download_as(&out)?;
    Ok(words.chunks_exact(2).take(cells.len()).map(|w| [w[0], w[1]]).collect())
}
