"""What the physics did in one window, as a movement label (the ground truth of
docs/design.md#finger-feasibility).

:func:`label_trace` names a window by its contact pattern, from the physics trace alone (the
sensor, the spectrum and the references play no part), so it can judge a classifier of
spectra, e.g. the surface-classification reward (:mod:`tactile_rl.envs.finger_task`):

- ``free``: no finger-surface contact at all;
- ``tap``: contact that starts and ends within the window (an impact, then release);
- ``onset``: free at the start, in contact at the end (the finger lands);
- ``lift-off``: in contact at the start, free at the end;
- then, for contact at both ends: ``pad slide`` when the pad is in contact for nearly the
  whole window (>= 90 %) and its contact point travels at least 3 mm at a median speed of at
  least 5 mm/s (the scripted slide: ~4 mm at ~13 mm/s); ``partial slide`` when the pad
  travels 1-3 mm; ``tip slide`` when the contact is mostly off the pad (tip or nail) and the
  fingertip travels at least 3 mm while touching; ``press`` otherwise (contact, little
  sliding).

Contact means a load above 0.05 N (as :func:`tactile_rl.envs.finger.scripted.summarise_contact`).
"""

from __future__ import annotations

import numpy as np

from tactile_rl.envs.finger.physics import PhysicsTrace

LABELS: tuple[str, ...] = ("free", "tap", "onset", "lift-off", "pad slide", "partial slide",
                           "tip slide", "press")
"""Every label :func:`label_trace` gives."""
CONTACT_N = 0.05
"""Load above which a phalanx touches the surface."""
PAD_FRACTION = 0.9
"""A pad slide keeps the pad on the surface for at least this fraction of the window."""
SLIDE_MM = 3.0
"""A pad or tip slide travels at least this far."""
PARTIAL_MM = 1.0
"""A partial slide travels at least this far (and less than ``SLIDE_MM``)."""
SLIDE_SPEED_MM_S = 5.0
"""A pad slide's median contact-point speed is at least this."""


def label_trace(trace: PhysicsTrace, dt_s: float) -> str:
    """The movement label (one of ``LABELS``) of one window's physics trace."""
    touch = trace.distal_normal_n > CONTACT_N
    if not touch.any():
        return "free"
    starts, ends = bool(touch[:3].any()), bool(touch[-3:].any())
    if not starts:
        return "onset" if ends else "tap"
    if not ends:
        return "lift-off"
    pad = trace.pad_normal_n > CONTACT_N
    if pad.mean() >= PAD_FRACTION:
        x_mm = trace.pad_pos_m[:, 0] * 1e3
        distance = abs(float(x_mm[pad][-1] - x_mm[pad][0]))
        speed = float(np.median(np.abs(np.gradient(x_mm))[pad])) / dt_s
        if distance >= SLIDE_MM and speed >= SLIDE_SPEED_MM_S:
            return "pad slide"
        return "partial slide" if distance >= PARTIAL_MM else "press"
    tip_mm = trace.tip_pos_m[touch, 0] * 1e3
    return "tip slide" if abs(float(tip_mm[-1] - tip_mm[0])) >= SLIDE_MM else "press"
