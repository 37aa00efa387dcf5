"""One combined volume per atlas: every structure's grid summed into one extinction and one
emission grid, rendered as one volume object in place of the structures' many overlapping ones
(:mod:`.volume`)."""
