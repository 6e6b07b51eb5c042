# no callbacks (eval.py)
