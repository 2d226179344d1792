"""Three books (2D boxes 1 x 3) in a row: a finger on each outer book anywhere on its perimeter (96 x 96
perimeter fractions, counter-clockwise from the book's lower-left corner), a third finger on the middle
book's top. Writes results/books_three_fingers/.

    python sweeps/books_three_fingers.py
"""

from _common import ROOT, run_spec

if __name__ == "__main__":
    s = run_spec(ROOT / "sweeps" / "specs" / "books_three_fingers.json", "books_three_fingers")
    print({k: s[k] for k in ("placements", "counts", "seconds_this_run")})
