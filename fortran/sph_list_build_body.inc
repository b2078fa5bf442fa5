! Body of one specialised list build (sph_neighbours); the including routine declares ndim.
! Sweeps the 3^ndim cells around each particle i and keeps the j within 2h + skin: all j
! for fluid i, fluid j only for boundary i (the only pairs the pair loops evaluate).
! Each i writes only its own column, in sweep order, so the list is thread independent.
! `most` returns the longest list; where it exceeds g%max_nb the caller grows and rebuilds.
integer, intent(in) :: n
real(wp), intent(in) :: pos(ndim, n)
integer, intent(in) :: kind(n)
type(grid_t), intent(inout) :: g
integer, intent(out) :: most

integer :: i, j, cell, o2, o3, seg, nseg, seg_lo(2), seg_hi(2), ic(max_dim), jc(max_dim), nb(max_dim), cnt, slots
real(wp) :: seg_shift(2), xi(ndim), dr(ndim), shift(max_dim), r2, cut2
logical :: fluid_i

nb = 0
nb(1:ndim) = 1
cut2 = g%cut2
slots = g%max_nb
most = 0
!$omp parallel do default(none) schedule(static) shared(n, pos, kind, g, nb, cut2, slots) &
!$omp   private(i, j, cell, o2, o3, seg, nseg, seg_lo, seg_hi, seg_shift, ic, jc, xi, dr, shift, r2, cnt, fluid_i) &
!$omp   reduction(max: most)
do i = 1, n
  xi = pos(:, i)
  fluid_i = kind(i) == kind_fluid
  cnt = 0
  if (.not. fluid_i) then
    ! a wall particle with no fluid in its neighbour cells has no pair to evaluate
    call grid_cell_coords(g, xi, ic)
    if (g%fluid_near(1 + ic(1) + g%nc(1) * (ic(2) + g%nc(2) * ic(3))) == 0) then
      g%nnb(i) = 0
      cycle
    end if
  end if
  include 'sph_neighbour_loop_begin.inc'
        if (.not. fluid_i .and. kind(j) /= kind_fluid) cycle
        cnt = cnt + 1
        if (cnt <= slots) g%nbr(cnt, i) = j
  include 'sph_neighbour_loop_end.inc'
  g%nnb(i) = cnt
  most = max(most, cnt)
end do
!$omp end parallel do
