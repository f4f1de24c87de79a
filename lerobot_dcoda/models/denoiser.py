"""The D-CODA denoiser: ONE network that denoises both arms' target latents together (paper Sec. III-A).

What it sees, per arm ``a`` (``A`` arms per sample: 2 for ``dcoda``, 1 for each of ``dmd``'s per-arm models):

* the noisy target residual ``x_t`` (the diffusion variable, see below);
* the source latent and, when the dataset has wrist depth, the latent of the source reprojected to the
  target pose (gripper pixels kept fixed) with its validity mask at latent resolution. RGB-only data pass
  the source latent again and an all-zero mask (the model is trained with such "depth dropout");
* the pose changes ``Δp^a`` and ``(Δp^a)^-1`` of every arm of the sample as cross-attention tokens (the
  paper's conditioning), i.e. ``Δp^l, (Δp^l)^-1, Δp^r, (Δp^r)^-1`` for the joint model.

Why a residual: FACTS.md §8 measured that on a CPU budget a model learns geometry from poses alone far too
slowly, while predicting the change relative to the (warped) source learns fast. The diffusion variable is
``x_0 = (z_target - z_base) / residual_scale`` with ``z_base`` the warped (or plain) source latent, so a
model that has learnt nothing yet already returns the warp.

Cross-arm coupling: convolutions run per arm (arms folded into the batch, an arm embedding added to the time
embedding), and at the low-resolution stages diffusers' ``BasicTransformerBlock`` self-attends over the
tokens of ALL arms of the sample at once, then cross-attends to the pose tokens: information flows between
the two target views (the reference's default keeps them independent). With ``num_arms=1`` the same code is
the independent per-arm baseline (Bimanual DMD).
"""

from __future__ import annotations

import torch
from diffusers.configuration_utils import ConfigMixin, register_to_config
from diffusers.models.attention import BasicTransformerBlock
from diffusers.models.embeddings import TimestepEmbedding, Timesteps
from diffusers.models.modeling_utils import ModelMixin
from diffusers.models.resnet import ResnetBlock2D
from torch import nn

from .autoencoder import _groups

POSE_DIM = 12  # rotation (9) and translation (3) of a 4x4 pose change


def pose_features(delta: torch.Tensor, translation_scale: float) -> torch.Tensor:
    """``(..., 4, 4)`` pose changes -> ``(..., 2, 12)``: [Δp, Δp^-1], translations divided by ``translation_scale``."""
    inv = torch.linalg.inv(delta)
    both = torch.stack([delta, inv], dim=-3)  # (..., 2, 4, 4)
    rot = both[..., :3, :3].flatten(-2)
    trans = both[..., :3, 3] / translation_scale
    return torch.cat([rot, trans], dim=-1)


class _JointAttention(nn.Module):
    """Self-attention over every arm's tokens of a sample + cross-attention to the pose tokens."""

    def __init__(self, channels: int, num_arms: int, tokens_per_arm: int, heads: int, context_dim: int) -> None:
        super().__init__()
        self.num_arms = num_arms
        self.norm = nn.GroupNorm(_groups(channels), channels)
        self.pos = nn.Parameter(torch.zeros(1, num_arms * tokens_per_arm, channels))
        nn.init.normal_(self.pos, std=0.02)
        self.block = BasicTransformerBlock(channels, heads, channels // heads, cross_attention_dim=context_dim)
        self.proj_out = nn.Conv2d(channels, channels, 1)
        nn.init.zeros_(self.proj_out.weight)
        nn.init.zeros_(self.proj_out.bias)

    def forward(self, h: torch.Tensor, context: torch.Tensor) -> torch.Tensor:
        ba, c, hh, ww = h.shape
        a = self.num_arms
        b = ba // a
        x = self.norm(h).reshape(b, a, c, hh * ww).permute(0, 1, 3, 2).reshape(b, a * hh * ww, c)
        x = self.block(x + self.pos, encoder_hidden_states=context)
        x = x.reshape(b, a, hh * ww, c).permute(0, 1, 3, 2).reshape(ba, c, hh, ww)
        return h + self.proj_out(x)


class DCodaDenoiser(ModelMixin, ConfigMixin):
    """v-prediction denoiser over ``(B, A, C, h, w)`` residual latents; see the module docstring."""

    @register_to_config
    def __init__(
        self,
        num_arms: int = 2,
        latent_channels: int = 8,
        latent_size: int = 32,
        block_out_channels: tuple[int, ...] = (64, 128),
        attention_levels: tuple[bool, ...] = (False, True),
        num_heads: int = 4,
        context_dim: int = 128,
        translation_scale: float = 0.05,
    ) -> None:
        super().__init__()
        chans = list(block_out_channels)
        if len(attention_levels) != len(chans):
            raise ValueError("attention_levels needs one flag per entry of block_out_channels")
        in_ch = 3 * latent_channels + 1  # noisy residual, source latent, warped latent, warp validity
        temb = 4 * chans[0]
        self.time_proj = Timesteps(chans[0], flip_sin_to_cos=True, downscale_freq_shift=0)
        self.time_embed = TimestepEmbedding(chans[0], temb)
        self.arm_embed = nn.Embedding(num_arms, temb)
        self.pose_embed = nn.Sequential(
            nn.Linear(POSE_DIM, context_dim), nn.SiLU(), nn.Linear(context_dim, context_dim)
        )
        self.token_type = nn.Parameter(torch.zeros(1, 2 * num_arms, context_dim))
        nn.init.normal_(self.token_type, std=0.02)
        self.conv_in = nn.Conv2d(in_ch, chans[0], 3, padding=1)

        def res(cin: int, cout: int) -> ResnetBlock2D:
            return ResnetBlock2D(
                in_channels=cin, out_channels=cout, temb_channels=temb, groups=_groups(cin), groups_out=_groups(cout)
            )

        def attn(level: int) -> nn.Module | None:
            if not attention_levels[level]:
                return None
            size = latent_size // 2**level
            return _JointAttention(chans[level], num_arms, size * size, num_heads, context_dim)

        self.down_res = nn.ModuleList()
        self.down_attn = nn.ModuleList()
        self.downsample = nn.ModuleList()
        for i, c in enumerate(chans):
            self.down_res.append(res(chans[i - 1] if i else chans[0], c))
            self.down_attn.append(attn(i) or nn.Identity())
            self.downsample.append(nn.Conv2d(c, c, 3, stride=2, padding=1) if i < len(chans) - 1 else nn.Identity())
        top = len(chans) - 1
        self.mid_res1 = res(chans[-1], chans[-1])
        self.mid_attn = attn(top) or nn.Identity()
        self.mid_res2 = res(chans[-1], chans[-1])
        self.up_res = nn.ModuleList()
        self.up_attn = nn.ModuleList()
        self.upsample = nn.ModuleList()
        for i in reversed(range(len(chans))):
            c = chans[i]
            self.up_res.append(res(2 * c, c))  # upsampled (or mid) features + the skip of this level
            self.up_attn.append(attn(i) or nn.Identity())
            self.upsample.append(
                nn.Sequential(nn.Conv2d(c, 4 * chans[i - 1], 3, padding=1), nn.PixelShuffle(2)) if i else nn.Identity()
            )
        self.norm_out = nn.GroupNorm(_groups(chans[0]), chans[0])
        self.conv_out = nn.Conv2d(chans[0], latent_channels, 3, padding=1)
        nn.init.zeros_(self.conv_out.weight)
        nn.init.zeros_(self.conv_out.bias)

    def _attend(self, block: nn.Module, h: torch.Tensor, context: torch.Tensor) -> torch.Tensor:
        return block(h, context) if isinstance(block, _JointAttention) else h

    def forward(
        self,
        sample: torch.Tensor,
        timestep: torch.Tensor,
        cond: torch.Tensor,
        pose: torch.Tensor,
    ) -> torch.Tensor:
        """``sample`` ``(B, A, C, h, w)``, ``timestep`` ``(B,)``, ``cond`` ``(B, A, 2C+1, h, w)``,
        ``pose`` ``(B, A, 2, 12)`` (from :func:`pose_features`) -> predicted v ``(B, A, C, h, w)``."""
        b, a = sample.shape[:2]
        if a != self.config.num_arms:
            raise ValueError(f"this denoiser is built for {self.config.num_arms} arm(s) per sample, got {a}")
        x = torch.cat([sample, cond], dim=2).flatten(0, 1)
        t = self.time_embed(self.time_proj(timestep.reshape(-1)).to(x.dtype))  # (B, temb)
        arm = self.arm_embed(torch.arange(a, device=x.device))  # (A, temb)
        temb = (t[:, None] + arm[None]).flatten(0, 1)
        context = self.pose_embed(pose.reshape(b, 2 * a, POSE_DIM)) + self.token_type

        h = self.conv_in(x)
        skips = []
        for res, att, down in zip(self.down_res, self.down_attn, self.downsample, strict=True):
            h = self._attend(att, res(h, temb), context)
            skips.append(h)
            h = down(h)
        h = self.mid_res2(self._attend(self.mid_attn, self.mid_res1(h, temb), context), temb)
        for res, att, up in zip(self.up_res, self.up_attn, self.upsample, strict=True):
            h = self._attend(att, res(torch.cat([h, skips.pop()], dim=1), temb), context)
            h = up(h)
        out = self.conv_out(nn.functional.silu(self.norm_out(h)))
        return out.reshape(b, a, *out.shape[1:])
