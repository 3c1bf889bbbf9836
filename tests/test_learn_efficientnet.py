"""EfficientNet-Lite0 written here, with the wheel's ImageNet weights: a real photo is classified right."""

import cv2
import imageio.v3 as iio
import matplotlib.cbook as cbook
import numpy as np
import torch

from tether.learn.efficientnet import SameConv2d, load_pretrained

MILITARY_UNIFORM = 652  # ImageNet class of matplotlib's sample photo of Grace Hopper


def test_same_padding_sizes_match_tensorflow():
    conv = SameConv2d(1, 1, 3, stride=2)
    for h, w in ((96, 128), (95, 127), (7, 5)):
        y = conv(torch.zeros(1, 1, h, w))
        assert y.shape[-2:] == (-(-h // 2), -(-w // 2))


def test_pretrained_weights_classify_a_photo():
    img = iio.imread(cbook.get_sample_data("grace_hopper.jpg", asfileobj=False))
    h, w = img.shape[:2]
    s = min(h, w)
    img = cv2.resize(img[(h - s) // 2 : (h - s) // 2 + s, (w - s) // 2 : (w - s) // 2 + s], (224, 224),
                     interpolation=cv2.INTER_AREA)
    net = load_pretrained()
    with torch.inference_mode():
        logits = net(net.preprocess(torch.from_numpy(np.ascontiguousarray(img)).permute(2, 0, 1)[None]))
    assert int(logits.argmax()) == MILITARY_UNIFORM
    assert not any(p.requires_grad for p in net.parameters())
    assert net.trunk(torch.zeros(1, 3, 96, 128), 4).shape == (1, 40, 12, 16)
