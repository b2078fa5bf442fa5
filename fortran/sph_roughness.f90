!> Roughness as a drag force (the source study's model; Nepf 1999 for canopies):
!>   a_D = -0.5 C_D a_f(z) |u| u
!> on fluid particles inside the roughness layer, a_f(z) the frontal area of the roughness
!> elements per unit fluid volume at height z, tabulated on a uniform grid in z (built from
!> the sphere packing in Python, sphysics_rough.roughness). Side walls: the same law with
!> a_f = 1 / thickness inside a layer of that thickness next to each side wall (3D).
!> Applied after the pair loop, like gravity; nothing is computed when C_D = 0.
module sph_roughness
  use sph_kinds, only: wp, errmsg_len
  use sph_options, only: options_t
  use sph_particles, only: particles_t, kind_fluid
  implicit none
  private
  public :: roughness_t, roughness_set_profile, roughness_apply, roughness_frontal_area

  !> The frontal-area profile a_f(z) on z0, z0 + dz, ..., z0 + (nz-1) dz; zero outside.
  type roughness_t
    integer :: nz = 0
    real(wp) :: z0 = 0.0_wp
    real(wp) :: dz = 1.0_wp
    real(wp), allocatable :: af(:)
  end type roughness_t

contains

  !> Stores a profile sampled on a uniform grid (z must be uniformly spaced and increasing).
  subroutine roughness_set_profile(rough, z, af, ierr, errmsg)
    type(roughness_t), intent(inout) :: rough
    real(wp), intent(in) :: z(:), af(:)
    integer, intent(out) :: ierr
    character(len=errmsg_len), intent(out) :: errmsg
    integer :: k
    real(wp) :: dz
    ierr = 0
    errmsg = ''
    if (size(z) < 2 .or. size(z) /= size(af)) then
      ierr = 1; write (errmsg, '(a,i0,a,i0,a)') 'drag profile: z (', size(z), ') and a_f (', size(af), &
        ') must have the same size >= 2'; return
    end if
    dz = (z(size(z)) - z(1)) / real(size(z) - 1, wp)
    if (.not. (dz > 0.0_wp)) then
      ierr = 1; errmsg = 'drag profile: z must increase'; return
    end if
    do k = 1, size(z)
      if (abs(z(k) - (z(1) + (k - 1) * dz)) > 1.0e-6_wp * dz) then
        ierr = 1; errmsg = 'drag profile: z must be uniformly spaced'; return
      end if
      if (.not. (af(k) >= 0.0_wp)) then
        ierr = 1; write (errmsg, '(a,i0,a)') 'drag profile: a_f(', k, ') must be >= 0'; return
      end if
    end do
    rough%nz = size(z)
    rough%z0 = z(1)
    rough%dz = dz
    if (allocated(rough%af)) deallocate(rough%af)
    allocate(rough%af(rough%nz), source=af)
  end subroutine roughness_set_profile

  !> a_f at height z, linear interpolation in the table, zero outside it.
  pure real(wp) function roughness_frontal_area(rough, z) result(a)
    type(roughness_t), intent(in) :: rough
    real(wp), intent(in) :: z
    real(wp) :: s
    integer :: k
    a = 0.0_wp
    if (rough%nz < 2) return
    s = (z - rough%z0) / rough%dz
    if (s < 0.0_wp .or. s > real(rough%nz - 1, wp)) return
    k = min(int(s) + 1, rough%nz - 1)
    s = s - real(k - 1, wp)
    a = (1.0_wp - s) * rough%af(k) + s * rough%af(k + 1)
  end function roughness_frontal_area

  !> Adds the bed and side-wall drag accelerations to the fluid particles; their streamwise
  !> component also into p%drag_acc (the momentum budget's drag term).
  subroutine roughness_apply(p, rough, opt)
    type(particles_t), intent(inout) :: p
    type(roughness_t), intent(in) :: rough
    type(options_t), intent(in) :: opt
    integer :: i, d
    real(wp) :: k, speed, y, wall_k

    d = p%dim
    wall_k = 0.0_wp
    if (opt%wall_drag_cd > 0.0_wp .and. d == 3) wall_k = 0.5_wp * opt%wall_drag_cd / opt%wall_drag_thickness
    if (opt%drag_cd <= 0.0_wp .and. wall_k <= 0.0_wp) then
      p%drag_acc(1:p%n) = 0.0_wp
      return
    end if
    !$omp parallel do default(none) shared(p, rough, opt, d, wall_k) private(i, k, speed, y)
    do i = 1, p%n
      p%drag_acc(i) = 0.0_wp
      if (p%kind(i) /= kind_fluid) cycle
      k = 0.0_wp
      if (opt%drag_cd > 0.0_wp) k = 0.5_wp * opt%drag_cd * roughness_frontal_area(rough, p%pos(d, i))
      if (wall_k > 0.0_wp) then
        y = p%pos(2, i)
        if (y - opt%wall_drag_y(1) < opt%wall_drag_thickness) k = k + wall_k
        if (opt%wall_drag_y(2) > opt%wall_drag_y(1) .and. opt%wall_drag_y(2) - y < opt%wall_drag_thickness) &
          k = k + wall_k
      end if
      if (k > 0.0_wp) then
        speed = sqrt(sum(p%vel(:, i)**2))
        p%acc(:, i) = p%acc(:, i) - k * speed * p%vel(:, i)
        ! kept for the momentum budget (the same product as in acc)
        p%drag_acc(i) = -k * speed * p%vel(1, i)
      end if
    end do
    !$omp end parallel do
  end subroutine roughness_apply

end module sph_roughness
