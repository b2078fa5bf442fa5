! Body of one specialised list build (sph_neighbours); the including routine declares ndim.
! Sweeps the 3^ndim cells around each particle i and keeps the j within 2h + skin: all j
! for fluid i, fluid j only for boundary i (the only pairs the pair loops evaluate).
! Each i writes only its own column, in sweep order, so the list is thread independent.
! `most` returns the longest list; where it exceeds g%max_nb the caller grows and rebuilds.
! With g%fluid_first a fluid i's normal entries, and its mirror entries, are each reordered
! fluid first (list_fluid_first).
integer, intent(in) :: n
real(wp), intent(in) :: pos(ndim, n)
integer, intent(in) :: kind(n)
! halo copies (sph_parallel) get no list: their owner evaluates their pairs
integer, intent(in) :: ghost(n)
type(grid_t), intent(inout) :: g
integer, intent(out) :: most

integer :: i, j, cell, o2, o3, seg, nseg, seg_lo(2), seg_hi(2), ic(max_dim), jc(max_dim), nb(max_dim), cnt, slots
integer :: cnt_normal, sa
real(wp) :: seg_shift(2), xi(ndim), dr(ndim), shift(max_dim), r2, cut2, sc, reach
logical :: fluid_i, mirror, take

nb = 0
nb(1:ndim) = 1
cut2 = g%cut2
slots = g%max_nb
most = 0
sa = g%sym_axis
sc = g%sym_coord
reach = sqrt(cut2)
!$omp parallel do default(none) schedule(static, 32) shared(n, pos, kind, ghost, g, nb, cut2, slots, sa, sc, reach) &
!$omp   private(i, j, cell, o2, o3, seg, nseg, seg_lo, seg_hi, seg_shift, ic, jc, xi, dr, shift, r2, cnt, fluid_i) &
!$omp   private(cnt_normal, mirror, take) &
!$omp   reduction(max: most)
do i = 1, n
  xi = pos(:, i)
  fluid_i = kind(i) == kind_fluid
  cnt = 0
  mirror = .false.
  g%nnb_m(i) = 0
  if (ghost(i) /= 0) then
    g%nnb(i) = 0
    cycle
  end if
  if (.not. fluid_i) then
    ! a wall particle with no fluid in its neighbour cells has no pair to evaluate
    call grid_cell_coords(g, xi, ic)
    if (g%fluid_near(1 + ic(1) + g%nc(1) * (ic(2) + g%nc(2) * ic(3))) == 0) then
      g%nnb(i) = 0
      cycle
    end if
  end if
  include 'sph_neighbour_loop_begin.inc'
        ! stored whatever take says; counted only when taken (past the slots: the spare last row)
        take = take .and. (fluid_i .or. kind(j) == kind_fluid)
        g%nbr(min(cnt + 1, slots + 1), i) = j
        cnt = cnt + merge(1, 0, take)
  include 'sph_neighbour_loop_end.inc'
  cnt_normal = cnt
  if (g%fluid_first .and. fluid_i .and. cnt <= slots) call list_fluid_first(g%nbr(1:cnt, i), kind)
  if (sa > 0) then
    if (xi(sa) > sc - reach) then
      ! the same sweep around the mirror image of i
      mirror = .true.
      xi(sa) = 2.0_wp * sc - xi(sa)
      include 'sph_neighbour_loop_begin.inc'
            take = take .and. (fluid_i .or. kind(j) == kind_fluid)
            g%nbr(min(cnt + 1, slots + 1), i) = j
            cnt = cnt + merge(1, 0, take)
      include 'sph_neighbour_loop_end.inc'
      g%nnb_m(i) = cnt - cnt_normal
      if (g%fluid_first .and. fluid_i .and. cnt <= slots) call list_fluid_first(g%nbr(cnt_normal + 1:cnt, i), kind)
    end if
  end if
  g%nnb(i) = cnt_normal
  most = max(most, cnt)
end do
!$omp end parallel do
