"""The MoFusion denoiser f(x_t, t, c) -> eps_hat, as `docs/MODEL.md` defines it.

Tensors are [batch, channels, frames] inside the U-Net (PyTorch's Conv1d layout); the motion
given to and returned by `forward` is [batch, frames, channels] like the Rust runtime's.
Module names are the tensor names of the model file; do not rename them.
"""
import math

import torch
import torch.nn as nn
import torch.nn.functional as F


def sinusoidal(position: torch.Tensor, width: int, base: float) -> torch.Tensor:
    """[..] positions -> [.., width]: half sin, half cos, frequency i = exp(-ln(base) i/(half-1))."""
    half = width // 2
    freq = torch.exp(
        -math.log(base) * torch.arange(half, dtype=torch.float64) / (half - 1)
    ).to(position.device)
    arg = position.to(torch.float64)[..., None] * freq
    return torch.cat([arg.sin(), arg.cos()], dim=-1)


class SinusoidalPosEmb(nn.Module):
    """The sinusoid in float64, handed on in the model's dtype (an empty buffer follows
    `.float()` / `.double()` to say which)."""

    def __init__(self, dim: int, base: float):
        super().__init__()
        self.dim, self.base = dim, base
        self.register_buffer("dtype_of_model", torch.zeros(0), persistent=False)

    def forward(self, t):
        return sinusoidal(t, self.dim, self.base).to(self.dtype_of_model.dtype)


class Conv1dBlock(nn.Module):
    """Conv1d(i, o, k, padding k//2) -> GroupNorm(groups) -> Mish."""

    def __init__(self, i, o, k, groups, eps):
        super().__init__()
        self.block = nn.Sequential(
            nn.Conv1d(i, o, k, padding=k // 2), nn.GroupNorm(groups, o, eps=eps), nn.Mish()
        )

    def forward(self, x):
        return self.block(x)


class ResBlock(nn.Module):
    """h = Conv1dBlock(i,o)(x) + Linear(Mish(temb)); h = Conv1dBlock(o,o)(h); h + residual(x)."""

    def __init__(self, i, o, temb_dim, k, groups, eps):
        super().__init__()
        self.blocks = nn.ModuleList(
            [Conv1dBlock(i, o, k, groups, eps), Conv1dBlock(o, o, k, groups, eps)]
        )
        self.time_mlp = nn.Sequential(nn.Mish(), nn.Linear(temb_dim, o))
        self.residual_conv = nn.Conv1d(i, o, 1) if i != o else nn.Identity()

    def forward(self, x, temb):
        h = self.blocks[0](x) + self.time_mlp(temb)[:, :, None]
        h = self.blocks[1](h)
        return h + self.residual_conv(x)


class Attention(nn.Module):
    """Multi-head attention; q/k/v projections without bias, the output projection with bias."""

    def __init__(self, d, context_dim, heads):
        super().__init__()
        self.heads = heads
        self.to_q = nn.Linear(d, d, bias=False)
        self.to_k = nn.Linear(context_dim, d, bias=False)
        self.to_v = nn.Linear(context_dim, d, bias=False)
        self.to_out = nn.Linear(d, d)

    def forward(self, h, kv_in, pe_q, pe_k, key_mask):
        """h [B, n, d]; kv_in [B, k, context_dim]; pe_q [n, d]; pe_k [k, d] or None;
        key_mask [B, k] bool (True = a real token) or None."""
        b, n, d = h.shape
        q = self.to_q(h) + pe_q
        k = self.to_k(kv_in)
        if pe_k is not None:
            k = k + pe_k
        v = self.to_v(kv_in)
        dh = d // self.heads
        q = q.view(b, n, self.heads, dh).transpose(1, 2)
        k = k.view(b, -1, self.heads, dh).transpose(1, 2)
        v = v.view(b, -1, self.heads, dh).transpose(1, 2)
        s = q @ k.transpose(-1, -2) / math.sqrt(dh)
        if key_mask is not None:
            s = s.masked_fill(~key_mask[:, None, None, :], float("-inf"))
        o = s.softmax(dim=-1) @ v
        return self.to_out(o.transpose(1, 2).reshape(b, n, d))


class CrossModalBlock(nn.Module):
    """x <- x + Attn(LN(x), c); x <- x + FFN(LN(x)), on x as n tokens of width d.

    Takes and returns [B, d, n] so that the U-Net stays in the Conv1d layout."""

    def __init__(self, d, context_dim, heads, ffn_mult, eps):
        super().__init__()
        self.norm1 = nn.LayerNorm(d, eps=eps)
        self.attn = Attention(d, context_dim if context_dim else d, heads)
        self.norm2 = nn.LayerNorm(d, eps=eps)
        self.ff = nn.Sequential(nn.Linear(d, ffn_mult * d), nn.GELU(), nn.Linear(ffn_mult * d, d))

    def forward(self, x, ctx, pe_q, pe_k, key_mask):
        x = x.transpose(1, 2)
        h = self.norm1(x)
        if ctx is None:  # no conditioning: self-attention, keys on the frames' own time axis
            x = x + self.attn(h, h, pe_q, pe_q, None)
        else:
            x = x + self.attn(h, ctx, pe_q, pe_k, key_mask)
        x = x + self.ff(self.norm2(x))
        return x.transpose(1, 2)


class Downsample1d(nn.Module):
    def __init__(self, d):
        super().__init__()
        self.conv = nn.Conv1d(d, d, 3, stride=2, padding=1)

    def forward(self, x):
        return self.conv(x)


class Upsample1d(nn.Module):
    def __init__(self, d):
        super().__init__()
        self.conv = nn.ConvTranspose1d(d, d, 4, stride=2, padding=1)

    def forward(self, x):
        return self.conv(x)


class MoFusionUNet(nn.Module):
    def __init__(self, cfg: dict):
        super().__init__()
        self.cfg = cfg
        dim, mults, k = cfg["dim"], cfg["mults"], cfg["kernel"]
        groups, heads, eps, ffn = cfg["groups"], cfg["heads"], cfg["norm_eps"], cfg["ffn_mult"]
        cond = cfg["conditioning"]
        self.kind = cond["kind"]
        ctx_dim = cond["context_dim"]
        channels = cfg["channels"]
        widths = [dim * m for m in mults]
        self.levels = len(mults)

        self.time_mlp = nn.Sequential(
            SinusoidalPosEmb(dim, cfg["time_embed_base"]),
            nn.Linear(dim, 4 * dim), nn.Mish(), nn.Linear(4 * dim, dim),
        )
        if self.kind == "audio":
            self.context_embed = nn.Sequential(nn.Linear(cond["input_dim"], ctx_dim))
        elif self.kind == "text":
            self.context_embed = nn.Sequential(
                nn.Linear(cond["input_dim"], ctx_dim), nn.GELU(), nn.Linear(ctx_dim, ctx_dim)
            )

        def res(i, o):
            return ResBlock(i, o, dim, k, groups, eps)

        def blk(d):
            return CrossModalBlock(d, ctx_dim, heads, ffn, eps)

        self.downs = nn.ModuleList()
        ins = [channels] + widths[:-1]
        for l, (i, o) in enumerate(zip(ins, widths)):
            last = l == self.levels - 1
            self.downs.append(nn.ModuleList([
                res(i, o), blk(o), res(o, o), blk(o),
                nn.Identity() if last else Downsample1d(o),
            ]))
        mid = widths[-1]
        self.mid_block1, self.mid_attn, self.mid_block2 = res(mid, mid), blk(mid), res(mid, mid)
        # Up from deep to shallow, one level fewer than down (the temporal U-Net of Diffuser):
        # the skip of level l (width d_l, n/2^l frames) joins at level l for l = L-1 .. 1.
        self.ups = nn.ModuleList()
        for l in range(self.levels - 1, 0, -1):
            o = widths[l - 1]
            self.ups.append(nn.ModuleList([
                res(2 * widths[l], o), blk(o), res(o, o), blk(o), Upsample1d(o),
            ]))
        # `level0_skip`: the final block also sees the skip of level 0 (full resolution), the
        # path a small model needs to carry the motion through (docs/MODEL.md)
        self.level0_skip = cfg.get("level0_skip", False)
        final_in = 2 * dim if self.level0_skip else dim
        self.final_conv = nn.Sequential(
            Conv1dBlock(final_in, dim, k, groups, eps), nn.Conv1d(dim, channels, 1)
        )

    def embed_context(self, context):
        """context [B, k, input_dim] -> c [B, k, context_dim]."""
        return self.context_embed(context)

    def forward(self, x, t, context=None, key_mask=None):
        """x [B, n, C]; t [B] timesteps; context [B, k, input_dim]; key_mask [B, k] bool.
        Returns the network output [B, n, C]: eps_hat, x0_hat or v_hat as the config's
        `diffusion.prediction` says (`prediction.py` turns it into the others). Runs in the
        dtype of `x` and the weights (float32 for training, float64 for reference vectors)."""
        cfg = self.cfg
        b, n, _ = x.shape
        if n % (2 ** (self.levels - 1)):
            raise ValueError(f"frames {n} not a multiple of {2 ** (self.levels - 1)}")
        dtype = x.dtype
        temb = self.time_mlp(t).to(dtype)
        c = None
        pe_k_pos = None
        if self.kind != "none":
            c = self.embed_context(context)
            if self.kind == "audio":
                # key j is the mel frame at j / tokens_per_second seconds
                pe_k_pos = (torch.arange(c.shape[1], dtype=torch.float64)
                            * cfg["fps"] / cfg["conditioning"]["tokens_per_second"])

        def pe(level, width):
            # query i at level l is the frame i * 2^l (the time i * 2^l / fps seconds)
            nq = n // 2 ** level
            pos = torch.arange(nq, dtype=torch.float64) * 2 ** level
            pe_q = sinusoidal(pos, width, cfg["time_embed_base"]).to(dtype)
            pe_k = None
            if pe_k_pos is not None:
                pe_k = sinusoidal(pe_k_pos, width, cfg["time_embed_base"]).to(dtype)
            return pe_q, pe_k

        h = x.transpose(1, 2)
        skips = []
        for l, (r0, a0, r1, a1, down) in enumerate(self.downs):
            pq, pk = pe(l, r0.time_mlp[1].out_features)
            h = r0(h, temb)
            h = a0(h, c, pq, pk, key_mask)
            h = r1(h, temb)
            h = a1(h, c, pq, pk, key_mask)
            skips.append(h)
            h = down(h)
        lv = self.levels - 1
        pq, pk = pe(lv, self.mid_block1.time_mlp[1].out_features)
        h = self.mid_block1(h, temb)
        h = self.mid_attn(h, c, pq, pk, key_mask)
        h = self.mid_block2(h, temb)
        for u, (r0, a0, r1, a1, up) in enumerate(self.ups):
            l = lv - u
            h = torch.cat([h, skips.pop()], dim=1)
            pq, pk = pe(l, r0.time_mlp[1].out_features)
            h = r0(h, temb)
            h = a0(h, c, pq, pk, key_mask)
            h = r1(h, temb)
            h = a1(h, c, pq, pk, key_mask)
            h = up(h)
        if self.level0_skip:
            h = torch.cat([h, skips.pop()], dim=1)
        h = self.final_conv(h)
        return h.transpose(1, 2)


def probe_modules(model: MoFusionUNet):
    """The modules whose outputs the reference dumps and the runtime checks, in forward order."""
    names = ["time_mlp"]
    if model.kind != "none":
        names.append("context_embed")
    for l in range(len(model.downs)):
        names += [f"downs.{l}.{j}" for j in range(4)]
        if l < len(model.downs) - 1:
            names.append(f"downs.{l}.4")
    names += ["mid_block1", "mid_attn", "mid_block2"]
    for u in range(len(model.ups)):
        names += [f"ups.{u}.{j}" for j in range(5)]
    names += ["final_conv.0", "final_conv.1"]
    return names
