// The joint hash table: open addressing with linear probing, keys inserted
// with atomic compare-and-swap. A key is a joint's full identity (never a
// lossy hash of it): two 31-bit words, each stored with KEY_TAG set, in two
// consecutive table words (2 slot, 2 slot + 1); a slot whose first word is
// EMPTY_KEY is empty, so two cells can never share a slot. Kernels that
// include this declare `table` (array<atomic<u32>>) and `status`
// (array<atomic<u32>>, STATUS_* indices).
//
// Each word of a slot is set once, from EMPTY_KEY, by compare-and-swap:
// the first by the first key whose probe reaches the empty slot, the second
// by the first key with that first word to reach it, whichever invocation
// that is. A key owns the slot whose two words are its own; an inserter
// that finds either word taken by another key probes on. So no inserter
// waits for another to finish writing a slot (an invocation stalled between
// its two exchanges holds nobody up), and once both words are set the
// slot's key never changes.

// The longest probe sequence this invocation walked; a kernel adds it to
// `status` once, with `flush_probe_length`, rather than per insertion.
var<private> longest_probe: u32;

fn flush_probe_length() {
    if longest_probe > 0u {
        atomicMax(&status[STATUS_LONGEST_PROBE], longest_probe);
    }
}

// A key as the table stores it: (high word, low word), KEY_TAG set in both.
fn tagged_key(high: u32, low: u32) -> vec2<u32> {
    return vec2<u32>(high, low) | vec2<u32>(KEY_TAG);
}

// The key of a joint cell: the cell (each coordinate
// below MAX_GRID = 2^12), the normal bucket (below 8), the level (below 16)
// and the key kind, packed without loss into 62 bits.
// src/render/pipe/joints.rs models this packing on the CPU (`cell_key`).
fn cell_key(kind: u32, level: u32, c: vec3<u32>, bucket: u32) -> vec2<u32> {
    let high = (kind << KEY_KIND_SHIFT) | (level << 12u) | c.x;
    let low = (bucket << 24u) | (c.y << 12u) | c.z;
    return tagged_key(high, low);
}

fn home_slot(key: vec2<u32>, mask: u32) -> u32 {
    return pcg_hash(key.x ^ pcg_hash(key.y)) & mask;
}

// The slot holding `key` (a tagged key; inserted if new), or NO_SLOT when
// `max_probe` slots from its home are all taken by other keys: the caller
// then reports a full table, which the host grows, never merging or
// dropping a joint. `mask` is the table size in slots minus one (a power
// of two).
fn insert_key(key: vec2<u32>, mask: u32, max_probe: u32, iterations: ptr<private, u32>) -> u32 {
    var slot = home_slot(key, mask);
    var probe = 0u;
    var word = 0u;
    // Each iteration either settles one word of the slot or retries a
    // spurious failure of the weak exchange; the bound keeps a pathological
    // table finite.
    for (var attempt = 0u; attempt < 4u * max_probe + 8u; attempt++) {
        *iterations += 1u;
        let r = atomicCompareExchangeWeak(&table[2u * slot + word], EMPTY_KEY, key[word]);
        if !r.exchanged && r.old_value == EMPTY_KEY {
            continue;
        }
        if r.exchanged && word == 1u {
            atomicAdd(&status[STATUS_JOINTS], 1u);
        }
        if r.exchanged || r.old_value == key[word] {
            if word == 1u {
                longest_probe = max(longest_probe, probe + 1u);
                return slot;
            }
            word = 1u;
        } else {
            probe += 1u;
            if probe >= max_probe {
                break;
            }
            slot = (slot + 1u) & mask;
            word = 0u;
        }
    }
    atomicAdd(&status[STATUS_TABLE_FULL], 1u);
    return NO_SLOT;
}

// The slot holding `key` (tagged) in a table no invocation is inserting
// into, or NO_SLOT when the key is not there (an empty slot ends its probe).
fn find_key(key: vec2<u32>, mask: u32, max_probe: u32) -> u32 {
    var slot = home_slot(key, mask);
    for (var probe = 0u; probe < max_probe; probe++) {
        let high = atomicLoad(&table[2u * slot]);
        if high == EMPTY_KEY {
            break;
        }
        if high == key.x && atomicLoad(&table[2u * slot + 1u]) == key.y {
            return slot;
        }
        slot = (slot + 1u) & mask;
    }
    return NO_SLOT;
}
