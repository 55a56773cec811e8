"""A narrow ResNet built from torchvision's residual blocks, with an FPN on res2..res5."""

from __future__ import annotations

from collections import OrderedDict

import torch
from torch import nn
from torchvision.models.resnet import BasicBlock, Bottleneck, ResNet
from torchvision.ops import FeaturePyramidNetwork

from sorter_gui.vision.diffddet.config import ModelConfig

FEATURE_NAMES = ("p2", "p3", "p4", "p5")
FEATURE_STRIDES = (4, 8, 16, 32)


class NarrowResNet(ResNet):
    """torchvision's ResNet with configurable stem and stage widths (trained from scratch).

    torchvision's constructor fixes the widths at 64..512; this reuses its ``_make_layer``
    and blocks but builds the stem and the four stages at the widths given.
    """

    def __init__(
        self,
        block: type[BasicBlock] | type[Bottleneck],
        layers: tuple[int, int, int, int],
        widths: tuple[int, int, int, int],
        stem_width: int,
    ) -> None:
        nn.Module.__init__(self)
        self._norm_layer = nn.BatchNorm2d
        self.dilation = 1
        self.groups = 1
        self.base_width = 64
        self.inplanes = stem_width
        self.conv1 = nn.Conv2d(3, stem_width, kernel_size=7, stride=2, padding=3, bias=False)
        self.bn1 = nn.BatchNorm2d(stem_width)
        self.relu = nn.ReLU(inplace=True)
        self.maxpool = nn.MaxPool2d(kernel_size=3, stride=2, padding=1)
        self.layer1 = self._make_layer(block, widths[0], layers[0])
        self.layer2 = self._make_layer(block, widths[1], layers[1], stride=2)
        self.layer3 = self._make_layer(block, widths[2], layers[2], stride=2)
        self.layer4 = self._make_layer(block, widths[3], layers[3], stride=2)
        self.out_channels = [w * block.expansion for w in widths]
        for m in self.modules():
            if isinstance(m, nn.Conv2d):
                nn.init.kaiming_normal_(m.weight, mode="fan_out", nonlinearity="relu")
            elif isinstance(m, nn.BatchNorm2d):
                nn.init.ones_(m.weight)
                nn.init.zeros_(m.bias)
        # zero-init the last BN of each residual branch: each block starts as identity
        for m in self.modules():
            if isinstance(m, Bottleneck):
                nn.init.zeros_(m.bn3.weight)
            elif isinstance(m, BasicBlock):
                nn.init.zeros_(m.bn2.weight)

    def forward(self, x: torch.Tensor) -> list[torch.Tensor]:  # type: ignore[override]
        x = self.maxpool(self.relu(self.bn1(self.conv1(x))))
        c2 = self.layer1(x)
        c3 = self.layer2(c2)
        c4 = self.layer3(c3)
        c5 = self.layer4(c4)
        return [c2, c3, c4, c5]


class Backbone(nn.Module):
    """Image (B, 3, H, W), normalised → FPN features p2..p5 with ``hidden_dim`` channels."""

    def __init__(self, cfg: ModelConfig) -> None:
        super().__init__()
        block = BasicBlock if cfg.block == "basic" else Bottleneck
        self.body = NarrowResNet(block, cfg.layers, cfg.widths, cfg.stem_width)
        self.fpn = FeaturePyramidNetwork(self.body.out_channels, cfg.hidden_dim)

    def forward(self, images: torch.Tensor) -> list[torch.Tensor]:
        feats = self.body(images)
        out = self.fpn(OrderedDict(zip(FEATURE_NAMES, feats, strict=True)))
        return [out[name] for name in FEATURE_NAMES]
