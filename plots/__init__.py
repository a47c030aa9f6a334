"""Figures of the paper's §V (Figs. 6-13) and ours, drawn from run and evaluation folders.

Each ``fig*.py`` holds one plotting function and a ``__main__``; ``python -m plots.all`` draws them all.
"""
