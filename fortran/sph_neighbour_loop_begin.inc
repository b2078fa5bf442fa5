! Opens the sweep over the candidate neighbours j of particle i (position xi) in the
! 3^ndim cells around it. The three cells of a row along x are contiguous in the sorted
! order, so each row is one j range (two where a periodic x seam splits it, the far part
! with its minimum-image shift). Inside: dr = r_i - r_j, r2 = |dr|^2, take = (r2 < cut2 and j /= i).
! Close with sph_neighbour_loop_end.inc.
! Needs: g (grid_t), pos(ndim, n), cut2 (real(wp)), xi(ndim), ic/jc(max_dim), nb(max_dim),
! shift(max_dim), o2, o3, seg, nseg, seg_lo(2), seg_hi(2), seg_shift(2), cell, j, dr(ndim), r2,
! mirror (logical: sweeping for the mirror image of i), take (logical).
call grid_cell_coords(g, xi, ic)
nseg = 1
seg_lo(1) = ic(1) - 1
seg_hi(1) = ic(1) + 1
seg_shift = 0.0_wp
if (g%periodic(1) == 0 .or. g%nc(1) < 3) then
  seg_lo(1) = max(0, seg_lo(1))
  seg_hi(1) = min(g%nc(1) - 1, seg_hi(1))
else if (seg_lo(1) < 0) then
  seg_lo(1) = 0
  nseg = 2
  seg_lo(2) = g%nc(1) - 1
  seg_hi(2) = g%nc(1) - 1
  seg_shift(2) = g%period(1)
else if (seg_hi(1) > g%nc(1) - 1) then
  seg_hi(1) = g%nc(1) - 1
  nseg = 2
  seg_lo(2) = 0
  seg_hi(2) = 0
  seg_shift(2) = -g%period(1)
end if
do o3 = -nb(3), nb(3)
  jc(3) = ic(3) + o3
  shift(3) = 0.0_wp
  if (ndim == 3) then
    if (jc(3) < 0) then
      if (g%periodic(3) == 0) cycle
      jc(3) = jc(3) + g%nc(3); shift(3) = g%period(3)
    else if (jc(3) >= g%nc(3)) then
      if (g%periodic(3) == 0) cycle
      jc(3) = jc(3) - g%nc(3); shift(3) = -g%period(3)
    end if
  end if
  do o2 = -nb(2), nb(2)
    jc(2) = ic(2) + o2
    shift(2) = 0.0_wp
    if (jc(2) < 0) then
      if (g%periodic(2) == 0) cycle
      jc(2) = jc(2) + g%nc(2); shift(2) = g%period(2)
    else if (jc(2) >= g%nc(2)) then
      if (g%periodic(2) == 0) cycle
      jc(2) = jc(2) - g%nc(2); shift(2) = -g%period(2)
    end if
    cell = 1 + g%nc(1) * (jc(2) + g%nc(2) * jc(3))
    do seg = 1, nseg
      shift(1) = seg_shift(seg)
      do j = g%cell_start(cell + seg_lo(seg)), g%cell_start(cell + seg_hi(seg) + 1) - 1
        dr = xi - pos(:, j) + shift(1:ndim)
        r2 = sum(dr * dr)
        ! a particle is its own neighbour only as a mirror image; take: j belongs to the list
        ! (the body decides without a branch: a quarter of the candidates, at random, would
        ! defeat a branch predictor)
        take = r2 < cut2 .and. (j /= i .or. mirror)
