"""The portable noise source of the runtime (core/src/diffusion/rng.rs), in Python:
xoshiro256++ seeded by SplitMix64, N(0, 1) by Box-Muller in float64, cast to float32."""
import math
import struct

MASK = (1 << 64) - 1


def _splitmix64(state):
    state = (state + 0x9E3779B97F4A7C15) & MASK
    z = state
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & MASK
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & MASK
    return state, z ^ (z >> 31)


def _rotl(x, k):
    return ((x << k) | (x >> (64 - k))) & MASK


class Rng:
    def __init__(self, seed: int):
        sm = seed & MASK
        s = []
        for _ in range(4):
            sm, v = _splitmix64(sm)
            s.append(v)
        self.s = s

    def next_u64(self) -> int:
        s = self.s
        result = (_rotl((s[0] + s[3]) & MASK, 23) + s[0]) & MASK
        t = (s[1] << 17) & MASK
        s[2] ^= s[0]
        s[3] ^= s[1]
        s[1] ^= s[2]
        s[0] ^= s[3]
        s[2] ^= t
        s[3] = _rotl(s[3], 45)
        return result

    def normal_pair(self):
        u1 = ((self.next_u64() >> 11) + 1) * (1.0 / (1 << 53))
        u2 = (self.next_u64() >> 11) * (1.0 / (1 << 53))
        r = math.sqrt(-2.0 * math.log(u1))
        theta = 2.0 * math.pi * u2
        return r * math.cos(theta), r * math.sin(theta)

    def normal(self, n: int):
        """n float32 values (as Python floats), pairs in order; an odd n drops the last spare."""
        out = []
        while len(out) < n:
            a, b = self.normal_pair()
            out.append(_f32(a))
            if len(out) < n:
                out.append(_f32(b))
        return out


def _f32(x: float) -> float:
    return struct.unpack("<f", struct.pack("<f", x))[0]
