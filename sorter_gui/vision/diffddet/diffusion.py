"""Box diffusion: the cosine schedule, corruption of ground truth for training, DDIM steps."""

from __future__ import annotations

import itertools
import math

import torch


def cosine_alphas_cumprod(timesteps: int, s: float = 0.008) -> torch.Tensor:
    """alpha_bar(t) for t = 0..T-1 of the cosine schedule (float64, betas clipped at 0.999)."""
    steps = timesteps + 1
    x = torch.linspace(0, timesteps, steps, dtype=torch.float64)
    f = torch.cos(((x / timesteps) + s) / (1 + s) * math.pi * 0.5) ** 2
    ac = f / f[0]
    betas = (1 - (ac[1:] / ac[:-1])).clamp(0, 0.999)
    return torch.cumprod(1.0 - betas, dim=0)


def box_cxcywh_to_xyxy(b: torch.Tensor) -> torch.Tensor:
    cx, cy, w, h = b.unbind(-1)
    return torch.stack([cx - 0.5 * w, cy - 0.5 * h, cx + 0.5 * w, cy + 0.5 * h], dim=-1)


def box_xyxy_to_cxcywh(b: torch.Tensor) -> torch.Tensor:
    x0, y0, x1, y1 = b.unbind(-1)
    return torch.stack([(x0 + x1) / 2, (y0 + y1) / 2, x1 - x0, y1 - y0], dim=-1)


class BoxDiffusion:
    """Schedule constants and the two directions of the box diffusion process."""

    def __init__(self, timesteps: int = 1000, scale: float = 2.0) -> None:
        self.timesteps = timesteps
        self.scale = scale
        ac = cosine_alphas_cumprod(timesteps)
        self.alphas_cumprod = ac.float()
        self.sqrt_ac = ac.sqrt().float()
        self.sqrt_1m_ac = (1 - ac).sqrt().float()
        self.sqrt_recip_ac = (1.0 / ac).sqrt().float()
        self.sqrt_recipm1_ac = (1.0 / ac - 1).sqrt().float()

    # --- training -----------------------------------------------------------------
    def corrupt(
        self,
        gt_cxcywh: torch.Tensor,
        num_proposals: int,
        generator: torch.Generator | None = None,
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Noisy proposals for one image.

        gt_cxcywh: (G, 4) normalised to [0, 1]. Returns (boxes (N, 4) normalised cxcywh, t).
        GT is padded with random boxes to N; with more GT than N a random subset is kept; an
        image without objects uses one whole-image box.
        """
        device = gt_cxcywh.device
        t = torch.randint(0, self.timesteps, (1,), generator=generator).to(device)
        noise = torch.randn(num_proposals, 4, generator=generator).to(device)
        g = gt_cxcywh.shape[0]
        if g == 0:
            gt_cxcywh = torch.tensor([[0.5, 0.5, 1.0, 1.0]], device=device)
            g = 1
        if g < num_proposals:
            pad = torch.randn(num_proposals - g, 4, generator=generator).to(device) / 6.0 + 0.5
            pad[:, 2:] = pad[:, 2:].clamp(min=1e-4)
            x0 = torch.cat([gt_cxcywh, pad], dim=0)
        elif g > num_proposals:
            keep = torch.randperm(g, generator=generator)[:num_proposals].to(device)
            x0 = gt_cxcywh[keep]
        else:
            x0 = gt_cxcywh
        x0 = (x0 * 2.0 - 1.0) * self.scale
        i = t.cpu()
        x = self.sqrt_ac[i].to(device) * x0 + self.sqrt_1m_ac[i].to(device) * noise
        x = x.clamp(-self.scale, self.scale)
        boxes = ((x / self.scale) + 1.0) / 2.0
        return boxes, t

    # --- inference ----------------------------------------------------------------
    def time_pairs(self, steps: int) -> list[tuple[int, int]]:
        """DDIM (t, t_next) pairs from linspace(-1, T-1, steps + 1) reversed."""
        times = torch.linspace(-1, self.timesteps - 1, steps + 1).long().tolist()[::-1]
        return list(itertools.pairwise(times))

    def signal_from_boxes(self, boxes_cxcywh_norm: torch.Tensor) -> torch.Tensor:
        return ((boxes_cxcywh_norm * 2.0) - 1.0) * self.scale

    def boxes_from_signal(self, x: torch.Tensor) -> torch.Tensor:
        return ((x.clamp(-self.scale, self.scale) / self.scale) + 1.0) / 2.0

    def predict_noise(self, x_t: torch.Tensor, t: int, x0: torch.Tensor) -> torch.Tensor:
        return (self.sqrt_recip_ac[t] * x_t - x0) / self.sqrt_recipm1_ac[t]

    def ddim_step(
        self,
        x0: torch.Tensor,
        eps: torch.Tensor,
        t: int,
        t_next: int,
        eta: float = 1.0,
        generator: torch.Generator | None = None,
    ) -> torch.Tensor:
        """x_{t_next} from the predicted x0 and noise (eta = 1 as DiffusionDet)."""
        if t_next < 0:
            return x0
        a = self.alphas_cumprod[t]
        a_next = self.alphas_cumprod[t_next]
        sigma = eta * ((1 - a / a_next) * (1 - a_next) / (1 - a)).sqrt()
        c = (1 - a_next - sigma**2).sqrt()
        noise = torch.randn(x0.shape, generator=generator).to(x0.device)
        return x0 * a_next.sqrt() + c * eps + sigma * noise
