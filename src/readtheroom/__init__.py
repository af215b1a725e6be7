"""readtheroom: social timing for service robots.

Cheap perceptual detectors (gaze shifts, proxemic entries) run on every frame and gate
a vision-language model, asked only at the moments that matter (Bu et al.,
"Using Vision-Language Models as Proxies for Social Intelligence in Human-Robot
Interaction"). The package reads like the pipeline::

    recordings -> perception -> stage1 -> stage2 -> decisions -> evaluation
"""

__version__ = "0.1.0"
