mission: bad
description: nothing
