! The pair walk of sph_neighbours, the one place where a loop body meets the neighbour list:
! the listed neighbours of particle i seen from its image `image` (1: i itself over its normal
! entries; 2, near a symmetry plane: i reflected at the plane over its mirror entries),
! compacted to the m entries inside the kernel support:
!   jl(1:m) the neighbour indices, drl(1:m, :) = x_image - x_j with the minimum image across a
!   periodic seam, r2l(1:m) = |dr|^2;
!   xi the image's position, sgn the signs that bring the image's vectors back into i's frame.
! With walk_seam_rule, upstream SPHysics' seam quirk drops the seam pairs that its cell sweep
! misses (grid_seam_pair_kept). The store is branch-free so that the loop stays simple; the
! consumer's loops over 1..m are independent per pair.
! Needs in scope (declared by the including body): ndim, g, pos, i, image, ker, seam_i,
! walk_seam_rule, period, inv_period, sa, sc and the locals xi, sgn, dr, r2, img, keep, k, j,
! k_lo, k_hi, m, jl, drl, r2l.
xi = pos(:, i)
sgn = 1.0_wp
k_lo = 1
k_hi = g%nnb(i)
if (image == 2) then
  xi(sa) = 2.0_wp * sc - xi(sa)
  sgn(sa) = -1.0_wp
  k_lo = g%nnb(i) + 1
  k_hi = g%nnb(i) + g%nnb_m(i)
end if
m = 0
! the entry is stored whatever the test says and m counts it only inside the support: no branch
! on the distance (a quarter of the candidates lie outside, at random, which a predictor misses)
if (seam_i) then
  do k = k_lo, k_hi
    j = g%nbr(k, i)
    dr = xi - pos(:, j)
    ! anint(dr / period) without the libm call: |dr| < period, so the image is -1, 0 or 1, and
    ! truncating 2 dr / period gives exactly anint's rounding half away from zero (one vector
    ! instruction; inv_period = 0 on the other axes gives 0 there); the clamp guards a dr that
    ! rounds to a whole period
    img = min(1.0_wp, max(-1.0_wp, aint(2.0_wp * (dr * inv_period))))
    dr = dr - period * img
    keep = .true.
    if (walk_seam_rule .and. img(1) /= 0.0_wp) keep = grid_seam_pair_kept(g, xi(1), pos(1, j))
    r2 = sum(dr * dr)
    jl(m + 1) = j
    drl(m + 1, :) = dr
    r2l(m + 1) = r2
    if (r2 < ker%support2 .and. keep) m = m + 1
  end do
else
  do k = k_lo, k_hi
    j = g%nbr(k, i)
    dr = xi - pos(:, j)
    r2 = sum(dr * dr)
    jl(m + 1) = j
    drl(m + 1, :) = dr
    r2l(m + 1) = r2
    m = m + merge(1, 0, r2 < ker%support2)
  end do
end if
