# string + string past the expression budget
mission: expr_concat
root:
  check: "len('a' * 10000 + 'a' * 10000) > battery"  # reads a name: a constant is refused
