# One object of an objectworld: its cell and its two colours (1-based colour indices).
uint32 x
uint32 y
uint8 inner_color
uint8 outer_color
