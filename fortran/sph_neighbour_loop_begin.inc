! Opens the sweep over the candidate neighbours j of particle i (position xi) in the
! 3^ndim cells around it, with the minimum-image shift on periodic axes. Inside, dr = r_i - r_j
! and r2 = |dr|^2 < (2h)^2, j /= i. Close with sph_neighbour_loop_end.inc.
! Needs: g (grid_t), pos(ndim, n), ker (kernel_t), xi(ndim), ic/jc(max_dim), nb(max_dim),
! shift(max_dim), o1, o2, o3, cell, j, dr(ndim), r2.
call grid_cell_coords(g, xi, ic)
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
    do o1 = -nb(1), nb(1)
      jc(1) = ic(1) + o1
      shift(1) = 0.0_wp
      if (jc(1) < 0) then
        if (g%periodic(1) == 0) cycle
        jc(1) = jc(1) + g%nc(1); shift(1) = g%period(1)
      else if (jc(1) >= g%nc(1)) then
        if (g%periodic(1) == 0) cycle
        jc(1) = jc(1) - g%nc(1); shift(1) = -g%period(1)
      end if
      cell = 1 + jc(1) + g%nc(1) * (jc(2) + g%nc(2) * jc(3))
      do j = g%cell_start(cell), g%cell_start(cell + 1) - 1
        dr = xi - pos(:, j) + shift(1:ndim)
        r2 = sum(dr * dr)
        if (r2 >= ker%support2 .or. j == i) cycle
