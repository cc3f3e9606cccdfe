# No control: every actuator force stays zero; the passive springs and dampers alone.
name: passive
description: no control (passive suspension and seat)
type: passive
