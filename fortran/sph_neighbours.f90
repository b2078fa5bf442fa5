!> Cell-linked-list neighbour search: cells of side >= 2h, particles sorted by cell.
!>
!> After grid_bin, particles of cell c are p(cell_start(c) : cell_start(c+1)-1), so a
!> neighbour sweep reads contiguous memory. Periodic axes wrap cells with a minimum-image
!> shift (at least three cells per periodic axis, so no cell is visited twice).
module sph_neighbours
  use sph_kinds, only: wp, max_dim, errmsg_len
  use sph_options, only: options_t
  use sph_particles, only: particles_t, particles_permute, kind_fluid
  implicit none
  private
  public :: grid_t, grid_init, grid_bin, grid_cell_coords

  !> The cell grid and the cell-sorted order of the particles.
  type grid_t
    integer :: dim = 2
    integer :: nc(max_dim) = 1              !< cells per axis
    integer :: periodic(max_dim) = 0
    real(wp) :: origin(max_dim) = 0.0_wp
    real(wp) :: inv_cell(max_dim) = 0.0_wp  !< 1 / cell side per axis
    real(wp) :: period(max_dim) = 0.0_wp    !< period length on periodic axes
    integer :: ncell = 0
    integer, allocatable :: cell_start(:)   !< (ncell + 1) first sorted index of each cell
    integer, allocatable :: cell_of(:)      !< cell of each particle (scratch)
    integer, allocatable :: order(:)        !< sorting permutation (scratch)
    integer, allocatable :: fluid_count(:)  !< fluid particles per cell
    integer, allocatable :: fluid_near(:)   !< 1 if the cell or a neighbour cell holds fluid
  end type grid_t

contains

  !> Builds the grid for the domain of `opt` and n particles; fails if it would be too large.
  subroutine grid_init(g, opt, n, ierr, errmsg)
    type(grid_t), intent(out) :: g
    type(options_t), intent(in) :: opt
    integer, intent(in) :: n
    integer, intent(out) :: ierr
    character(len=errmsg_len), intent(out) :: errmsg
    real(wp) :: length, cell_min
    integer :: d
    real(wp) :: ncell_real

    ierr = 0
    errmsg = ''
    g%dim = opt%dim
    cell_min = 2.0_wp * opt%h
    ncell_real = 1.0_wp
    do d = 1, opt%dim
      length = opt%domain_max(d) - opt%domain_min(d)
      g%origin(d) = opt%domain_min(d)
      g%periodic(d) = opt%periodic(d)
      if (opt%periodic(d) == 1) then
        g%nc(d) = max(1, int(length / cell_min))
        g%period(d) = length
      else
        g%nc(d) = max(1, ceiling(length / cell_min))
      end if
      g%inv_cell(d) = real(g%nc(d), wp) / length
      if (opt%periodic(d) == 0) g%inv_cell(d) = 1.0_wp / cell_min
      ncell_real = ncell_real * real(g%nc(d), wp)
    end do
    if (ncell_real > 2.0e8_wp) then
      ierr = 1
      write (errmsg, '(a,es10.3,a)') 'the domain needs ', ncell_real, &
        ' neighbour cells (allowed at most 2e8): shrink domain_min/domain_max or increase dx'
      return
    end if
    g%ncell = product(g%nc(1:opt%dim))
    allocate(g%cell_start(g%ncell + 1), g%cell_of(n), g%order(n), g%fluid_count(g%ncell), g%fluid_near(g%ncell))
  end subroutine grid_init

  !> Integer cell coordinates (0-based, clamped to the grid) of position x.
  pure subroutine grid_cell_coords(g, x, ic)
    type(grid_t), intent(in) :: g
    real(wp), intent(in) :: x(:)
    integer, intent(out) :: ic(max_dim)
    integer :: d
    ic = 0
    do d = 1, g%dim
      ic(d) = min(g%nc(d) - 1, max(0, int((x(d) - g%origin(d)) * g%inv_cell(d))))
    end do
  end subroutine grid_cell_coords

  !> Sorts the particles by cell (stable counting sort) and fills cell_start.
  subroutine grid_bin(g, p)
    type(grid_t), intent(inout) :: g
    type(particles_t), intent(inout) :: p
    integer :: i, c, ic(max_dim), slot

    do i = 1, p%n
      call grid_cell_coords(g, p%pos(:, i), ic)
      g%cell_of(i) = 1 + ic(1) + g%nc(1) * (ic(2) + g%nc(2) * ic(3))
    end do
    g%cell_start = 0
    do i = 1, p%n
      g%cell_start(g%cell_of(i) + 1) = g%cell_start(g%cell_of(i) + 1) + 1
    end do
    g%cell_start(1) = 1
    do c = 2, g%ncell + 1
      g%cell_start(c) = g%cell_start(c) + g%cell_start(c - 1)
    end do
    ! place particles; cell_start(c) is used as the running slot, then restored
    do i = 1, p%n
      c = g%cell_of(i)
      slot = g%cell_start(c)
      g%order(slot) = i
      g%cell_start(c) = slot + 1
    end do
    do c = g%ncell, 2, -1
      g%cell_start(c) = g%cell_start(c - 1)
    end do
    g%cell_start(1) = 1
    call particles_permute(p, g%order)
    call mark_fluid_cells(g, p)
  end subroutine grid_bin

  !> fluid_near(c) = 1 where cell c or one of its neighbours holds fluid, so boundary
  !> particles far from the fluid skip their neighbour sweep.
  subroutine mark_fluid_cells(g, p)
    type(grid_t), intent(inout) :: g
    type(particles_t), intent(in) :: p
    integer :: i, c, ix, iy, iz, ox, oy, oz, jx, jy, jz, lo(max_dim), hi(max_dim)

    g%fluid_count = 0
    do i = 1, p%n
      if (p%kind(i) == kind_fluid) g%fluid_count(g%cell_of(g%order(i))) = &
        g%fluid_count(g%cell_of(g%order(i))) + 1
    end do
    lo = 0
    hi = 0
    lo(1:g%dim) = -1
    hi(1:g%dim) = 1
    g%fluid_near = 0
    do iz = 0, g%nc(3) - 1
      do iy = 0, g%nc(2) - 1
        do ix = 0, g%nc(1) - 1
          c = 1 + ix + g%nc(1) * (iy + g%nc(2) * iz)
          if (g%fluid_count(c) == 0) cycle
          do oz = lo(3), hi(3)
            jz = wrap(iz + oz, 3)
            if (jz < 0) cycle
            do oy = lo(2), hi(2)
              jy = wrap(iy + oy, 2)
              if (jy < 0) cycle
              do ox = lo(1), hi(1)
                jx = wrap(ix + ox, 1)
                if (jx < 0) cycle
                g%fluid_near(1 + jx + g%nc(1) * (jy + g%nc(2) * jz)) = 1
              end do
            end do
          end do
        end do
      end do
    end do

  contains

    !> Cell index along axis d with periodic wrap; -1 outside a non-periodic grid.
    integer function wrap(k, d)
      integer, intent(in) :: k, d
      wrap = k
      if (k < 0 .or. k >= g%nc(d)) then
        wrap = -1
        if (g%periodic(d) == 1) wrap = modulo(k, g%nc(d))
      end if
    end function wrap
  end subroutine mark_fluid_cells

end module sph_neighbours
