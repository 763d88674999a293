mission: bad
root:
	sequence: []
