"""The axes a plot draws on when the caller gives none: pyplot's current axes while they are empty, else new ones.

So ``run.plot()`` then ``cert.plot_sigma()`` gives two figures (the second never draws over the first), while
``plt.subplots()`` or ``plt.figure()`` followed by a plot call draws there, as pyplot users expect.  The
backend is never changed.
"""

__all__ = ["axes_to_draw_on"]


def axes_to_draw_on(figsize=(6.4, 3.2)):
    """Pyplot's current axes if a figure is open and its current axes hold nothing yet; else a new figure's."""
    import matplotlib.pyplot as plt
    if plt.get_fignums():
        fig = plt.gcf()
        if not fig.axes:
            return fig.add_subplot()
        ax = fig.gca()
        if not (ax.lines or ax.collections or ax.images or ax.patches or ax.texts):
            return ax
    _, ax = plt.subplots(figsize=figsize, layout="constrained")
    return ax
