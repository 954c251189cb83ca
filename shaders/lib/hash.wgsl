// The joint hash table: open addressing with linear probing, keys inserted
// with atomic compare-and-swap. A key is a joint's full identity (never a
// lossy hash of it) and 0 marks an empty slot, so two cells can never share a
// slot (EMPTY_KEY). Kernels that include this declare `table`
// (array<atomic<u32>>) and `status` (array<atomic<u32>>, STATUS_* indices).

// The longest probe sequence this invocation walked; a kernel adds it to
// `status` once, with `flush_probe_length`, rather than per insertion.
var<private> longest_probe: u32;

fn flush_probe_length() {
    if longest_probe > 0u {
        atomicMax(&status[STATUS_LONGEST_PROBE], longest_probe);
    }
}

// The slot holding `key` (inserting it if new), or NO_SLOT when `max_probe`
// slots from its home are all taken by other keys: the caller then reports a
// full table, which the host grows, never merging or dropping a joint.
// `mask` is the table size minus one (a power of two).
fn insert_key(key: u32, mask: u32, max_probe: u32, iterations: ptr<private, u32>) -> u32 {
    var slot = pcg_hash(key) & mask;
    var probe = 0u;
    // Each iteration either advances the probe or retries a spurious failure
    // of the weak exchange; the bound keeps a pathological table finite.
    for (var attempt = 0u; attempt < 2u * max_probe + 8u; attempt++) {
        *iterations += 1u;
        let r = atomicCompareExchangeWeak(&table[slot], EMPTY_KEY, key);
        if r.exchanged {
            atomicAdd(&status[STATUS_JOINTS], 1u);
        }
        if r.exchanged || r.old_value == key {
            longest_probe = max(longest_probe, probe + 1u);
            return slot;
        }
        if r.old_value != EMPTY_KEY {
            probe += 1u;
            if probe >= max_probe {
                break;
            }
            slot = (slot + 1u) & mask;
        }
    }
    atomicAdd(&status[STATUS_TABLE_FULL], 1u);
    return NO_SLOT;
}

// The slot holding `key` in a table no invocation is inserting into, or
// NO_SLOT when the key is not there (an empty slot ends its probe).
fn find_key(key: u32, mask: u32, max_probe: u32) -> u32 {
    var slot = pcg_hash(key) & mask;
    for (var probe = 0u; probe < max_probe; probe++) {
        let k = atomicLoad(&table[slot]);
        if k == key {
            return slot;
        }
        if k == EMPTY_KEY {
            break;
        }
        slot = (slot + 1u) & mask;
    }
    return NO_SLOT;
}
