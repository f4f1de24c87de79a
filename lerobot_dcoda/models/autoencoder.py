"""A small KL autoencoder for wrist images: the latent space the D-CODA denoiser works in (issue 4 item 1).

Why our own: no pretrained image autoencoder is obtainable offline (FACTS.md §6: no VQGAN, SD-VAE or TAESD
weights in any package), and the reference's VQGAN would be far too slow on a 2-core CPU anyway. Why this
shape: every pixel-rate convolution on a CPU costs as much as a whole low-resolution stage, so the image is
folded into channels first (``PixelUnshuffle``) and unfolded last (``PixelShuffle``), with diffusers'
``ResnetBlock2D`` doing the work at 1/2, 1/4 (and 1/8) resolution. A 128x128 wrist image becomes a
``latent_channels x 32 x 32`` latent by default (factor 4), small enough for a few-step denoiser on a CPU
and rich enough for >= 30 dB reconstructions (``benchmarks/nvs_quality.py`` reports it).

Configs and weights follow the ``save_pretrained`` / ``from_pretrained`` habit (``config.json`` +
safetensors) through diffusers' ``ModelMixin`` / ``ConfigMixin``.
"""

from __future__ import annotations

import torch
from diffusers.configuration_utils import ConfigMixin, register_to_config
from diffusers.models.modeling_utils import ModelMixin
from diffusers.models.resnet import ResnetBlock2D
from torch import nn


def _groups(channels: int) -> int:
    for g in (32, 16, 8, 4, 2, 1):
        if channels % g == 0 and channels // g >= 4:
            return g
    return 1


class _Res(ResnetBlock2D):
    """diffusers' residual block without a time embedding (so it can sit in ``nn.Sequential``)."""

    def forward(self, x: torch.Tensor) -> torch.Tensor:  # type: ignore[override]
        return super().forward(x, None)


def _res(cin: int, cout: int) -> _Res:
    return _Res(in_channels=cin, out_channels=cout, temb_channels=None, groups=_groups(cin), groups_out=_groups(cout))


class WristAutoencoder(ModelMixin, ConfigMixin):
    """KL autoencoder: ``encode(x in [-1, 1]) -> (mean, logvar)``, ``decode(z) -> x``.

    ``block_out_channels[i]`` is the width at resolution ``H / 2^(i+1)``; the latent lives at the last one,
    i.e. ``downsample_factor = 2 ** len(block_out_channels)``. ``scaling_factor`` (set after training from
    the latents' standard deviation) brings latents to unit scale for the diffusion model, as in LDM.
    """

    @register_to_config
    def __init__(
        self,
        image_size: int = 128,
        in_channels: int = 3,
        latent_channels: int = 8,
        block_out_channels: tuple[int, ...] = (64, 128),
        layers_per_block: int = 1,
        scaling_factor: float = 1.0,
        decoder_layers_per_block: int | None = None,
    ) -> None:
        super().__init__()
        dec_layers = layers_per_block + 1 if decoder_layers_per_block is None else decoder_layers_per_block
        chans = list(block_out_channels)
        enc: list[nn.Module] = [nn.PixelUnshuffle(2), nn.Conv2d(4 * in_channels, chans[0], 3, padding=1)]
        for i, c in enumerate(chans):
            if i:
                enc.append(nn.Conv2d(chans[i - 1], c, 3, stride=2, padding=1))
            enc += [_res(c, c) for _ in range(layers_per_block)]
        enc += [
            nn.GroupNorm(_groups(chans[-1]), chans[-1]),
            nn.SiLU(),
            nn.Conv2d(chans[-1], 2 * latent_channels, 3, padding=1),
        ]
        self.encoder = nn.Sequential(*enc)

        dec: list[nn.Module] = [nn.Conv2d(latent_channels, chans[-1], 3, padding=1)]
        for i in reversed(range(len(chans))):
            c = chans[i]
            dec += [_res(c, c) for _ in range(dec_layers)]
            if i:
                # sub-pixel upsampling: cheaper on a CPU than nearest + conv at the higher resolution
                dec += [nn.Conv2d(c, 4 * chans[i - 1], 3, padding=1), nn.PixelShuffle(2)]
        dec += [
            nn.GroupNorm(_groups(chans[0]), chans[0]),
            nn.SiLU(),
            nn.Conv2d(chans[0], 4 * in_channels, 3, padding=1),
        ]
        dec.append(nn.PixelShuffle(2))
        self.decoder = nn.Sequential(*dec)

    def grown_decoder(self, extra_blocks: int) -> WristAutoencoder:
        """A copy with ``extra_blocks`` more residual blocks per decoder stage, each starting as the identity
        (zeroed last convolution), so the copy decodes exactly like this model until it is trained: more decoder
        capacity for a refinement that keeps the encoder, hence the latent space, untouched."""
        cfg = {k: v for k, v in self.config.items() if not k.startswith("_")}
        cfg["decoder_layers_per_block"] = self._decoder_layers + extra_blocks
        new = type(self)(**cfg)
        new.encoder.load_state_dict(self.encoder.state_dict())
        old_mods, new_mods = list(self.decoder), list(new.decoder)
        i = 0
        for j, m in enumerate(new_mods):
            if isinstance(m, _Res) and not (i < len(old_mods) and isinstance(old_mods[i], _Res)):
                nn.init.zeros_(m.conv2.weight)  # a residual block with no residual: the identity
                nn.init.zeros_(m.conv2.bias)
                continue
            if type(old_mods[i]) is not type(m):
                raise RuntimeError(f"decoder layouts diverge at layer {j}: {type(old_mods[i])} vs {type(m)}")
            m.load_state_dict(old_mods[i].state_dict())
            i += 1
        return new.to(self.device, self.dtype)

    @property
    def _decoder_layers(self) -> int:
        n = self.config.decoder_layers_per_block
        return self.config.layers_per_block + 1 if n is None else n

    @property
    def downsample_factor(self) -> int:
        return 2 ** len(self.config.block_out_channels)

    @property
    def latent_size(self) -> int:
        return self.config.image_size // self.downsample_factor

    def encode(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``(mean, logvar)`` of the posterior, unscaled (multiply by ``scaling_factor`` for the denoiser)."""
        mean, logvar = self.encoder(x).chunk(2, dim=1)
        return mean, logvar.clamp(-30.0, 20.0)

    def decode(self, z: torch.Tensor) -> torch.Tensor:
        return self.decoder(z)

    def forward(self, x: torch.Tensor, sample: bool = True) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Reconstruction, posterior mean and logvar (for the KL term)."""
        mean, logvar = self.encode(x)
        z = mean + torch.randn_like(mean) * (0.5 * logvar).exp() if sample else mean
        return self.decode(z), mean, logvar

    # uint8 images <-> scaled latents, the form the synthesizers use
    @torch.no_grad()
    def encode_images(self, images: torch.Tensor, batch_size: int = 64) -> torch.Tensor:
        """``uint8 (N, H, W, 3)`` -> scaled latents ``float (N, C, h, w)`` (posterior means)."""
        out = []
        for i in range(0, len(images), batch_size):
            x = images[i : i + batch_size].to(self.device).permute(0, 3, 1, 2).float() / 127.5 - 1.0
            out.append(self.encode(x)[0].float() * self.config.scaling_factor)  # float32 under autocast too
        return torch.cat(out) if out else torch.empty(0)

    @torch.no_grad()
    def decode_images(self, latents: torch.Tensor, batch_size: int = 64) -> torch.Tensor:
        """Scaled latents -> ``uint8 (N, H, W, 3)``."""
        out = []
        for i in range(0, len(latents), batch_size):
            x = self.decode(latents[i : i + batch_size].to(self.device) / self.config.scaling_factor)
            # float32 before quantising: bfloat16 (autocast) has 8 mantissa bits, too few for 0..255 steps
            out.append(((x.float().clamp(-1, 1) + 1) * 127.5).round().to(torch.uint8).permute(0, 2, 3, 1).cpu())
        return torch.cat(out) if out else torch.empty(0, dtype=torch.uint8)
