!> Particle storage as a structure of arrays, vectors stored as (dim, n).
!>
!> Particles are reordered by cell at every neighbour rebuild (sph_neighbours);
!> `id` keeps each particle's original 0-based index so that outputs can be put
!> back in input order.
module sph_particles
  use sph_kinds, only: wp
  implicit none
  private
  public :: particles_t, particles_alloc, particles_permute
  public :: particles_record_size, particles_pack, particles_unpack
  public :: neighbour_record_size, neighbour_pack, neighbour_unpack
  public :: kind_fluid, kind_boundary
  public :: pair_fields_of, pf_mass, pf_rho, pf_pr, pf_vol, pf_fluid, pf_sound, pf_nu_t, pf_tau, pf_strain

  !> Particle kinds.
  integer, parameter :: kind_fluid = 0, kind_boundary = 1
  !> A particle's pair-field record (particles_t%pair_fields): velocity (dim entries), the velocity
  !> the viscous terms see (dim), then, at 2*dim + these offsets: mass, density, P/rho^2, volume
  !> m/rho, 1 for fluid and 0 for a wall, sound speed, eddy viscosity, isotropic SPS stress / rho^2,
  !> the strain rate that the modified SPS averages.
  integer, parameter :: pf_mass = 1, pf_rho = 2, pf_pr = 3, pf_vol = 4, pf_fluid = 5, pf_sound = 6, pf_nu_t = 7, &
                        pf_tau = 8, pf_strain = 9

  !> The particle state, its rates and the start-of-step copy used by the integrators.
  type particles_t
    integer :: dim = 0                       !< spatial dimension
    integer :: n = 0                         !< number of particles
    real(wp), allocatable :: pos(:,:)        !< position (dim, n) [m]
    real(wp), allocatable :: vel(:,:)        !< velocity (dim, n) [m/s]
    real(wp), allocatable :: rho(:)          !< density
    real(wp), allocatable :: mass(:)         !< mass
    real(wp), allocatable :: press(:)        !< pressure (from the equation of state)
    real(wp), allocatable :: sound(:)        !< speed of sound (from the equation of state)
    real(wp), allocatable :: p_over_rho2(:)  !< press / rho**2, cached for the pair loop
    integer, allocatable :: kind(:)          !< kind_fluid or kind_boundary
    integer, allocatable :: id(:)            !< original 0-based index
    real(wp), allocatable :: acc(:,:)        !< d vel / dt of the last force evaluation
    real(wp), allocatable :: drho(:)         !< d rho / dt of the last force evaluation
    real(wp), allocatable :: xsph(:,:)       !< XSPH velocity correction (without eps)
    real(wp), allocatable :: vel_visc(:,:)   !< velocity seen by viscous terms (wall ghost velocity)
    real(wp), allocatable :: vel_grad(:,:)   !< (dim*dim, n) velocity gradient d u_a / d x_b, a fastest (SPS)
    real(wp), allocatable :: sps_tau(:,:)    !< (dim*dim, n) SPS stress / rho^2, used at the next stage
    !> (dim*dim, n) the quadratic (anisotropic) SPS stress / rho^2 of the eddy-viscosity form
    !> (physics.sps_nonlinear; zero when off), used at the next stage
    real(wp), allocatable :: sps_nl(:,:)
    !> (3, n) modified SPS with physics.sps_resolved_time: running averages of the resolved shear
    !> stress, the modelled shear stress and the mean shear dU/dz of the particle's bin (sph_resolved_stress)
    real(wp), allocatable :: sps_resolved(:,:)
    real(wp), allocatable :: nu_t(:)         !< SPS eddy viscosity [m2/s]
    real(wp), allocatable :: drag_acc(:)     !< streamwise drag acceleration (bed and side walls) of the last evaluation
    real(wp), allocatable :: visc_rate(:)    !< max over pairs of r.v/(r^2+eta^2), for the time step
    real(wp), allocatable :: pos_start(:,:)  !< state at the start of the step
    real(wp), allocatable :: vel_start(:,:)
    real(wp), allocatable :: rho_start(:)
    real(wp), allocatable :: shift(:,:)      !< (2*dim+1, n) particle shifting: shift, velocity and density corrections
    real(wp), allocatable :: rwork(:)        !< scratch for permutations, max(dim*dim, 2*dim+1)*n
    !> (pair_fields_of(dim), n) what the pair loop reads of a neighbour, one record per particle, packed
    !> at each force evaluation (sph_forces): one or two cache lines per neighbour instead of one
    !> per field; never permuted or saved
    real(wp), allocatable :: pair_fields(:,:)
    integer, allocatable :: iwork(:)         !< scratch for permutations, n
    !> 1 for a halo copy of a particle that another rank owns (sph_parallel), 0 for the particles
    !> this process advances; all 0 in a one-process run
    integer, allocatable :: ghost(:)
  end type particles_t

contains

  !> Length of the pair-field record in dim dimensions.
  pure integer function pair_fields_of(dim)
    integer, intent(in) :: dim
    pair_fields_of = 2 * dim + pf_strain
  end function pair_fields_of

  !> Allocates every array for n particles in dim dimensions and zeroes them.
  subroutine particles_alloc(p, dim, n, stat)
    type(particles_t), intent(inout) :: p
    integer, intent(in) :: dim, n
    integer, intent(out) :: stat   !< 0, or the allocator's code when memory ran out (nothing allocated then)
    integer :: i, st(3)

    p%dim = dim
    p%n = n
    if (allocated(p%pos)) deallocate(p%pos, p%vel, p%rho, p%mass, p%press, p%sound, p%p_over_rho2, &
        p%kind, p%id, p%acc, p%drho, p%xsph, p%vel_visc, p%vel_grad, p%sps_tau, p%sps_nl, p%sps_resolved, &
        p%nu_t, p%drag_acc, p%visc_rate, &
        p%pos_start, p%vel_start, p%rho_start, &
        p%rwork, p%iwork, p%shift, p%pair_fields, p%ghost)
    ! stat=: running out of memory is an error the caller reports, not an abort of the process
    allocate(p%pos(dim, n), p%vel(dim, n), p%acc(dim, n), p%xsph(dim, n), p%vel_visc(dim, n), p%pos_start(dim, n), &
             p%vel_start(dim, n), p%vel_grad(dim * dim, n), p%sps_tau(dim * dim, n), p%sps_nl(dim * dim, n), p%nu_t(n), &
             p%drag_acc(n), p%sps_resolved(3, n), stat=st(1))
    allocate(p%rho(n), p%mass(n), p%press(n), p%sound(n), p%p_over_rho2(n), p%drho(n), &
             p%visc_rate(n), p%rho_start(n), p%rwork(max(dim * dim, 2 * dim + 1) * n), stat=st(2))
    allocate(p%kind(n), p%id(n), p%iwork(n), p%ghost(n), p%shift(2 * dim + 1, n), p%pair_fields(pair_fields_of(dim), n), &
             stat=st(3))
    stat = maxval(abs(st))
    if (stat /= 0) then
      ! a failed multi-object allocate may leave some of its objects allocated: free each one
      call free2(p%pos); call free2(p%vel); call free2(p%acc); call free2(p%xsph); call free2(p%vel_visc)
      call free2(p%pos_start); call free2(p%vel_start); call free2(p%vel_grad); call free2(p%sps_tau)
      call free2(p%sps_nl); call free2(p%sps_resolved)
      call free2(p%shift); call free2(p%pair_fields)
      call free1(p%nu_t); call free1(p%drag_acc); call free1(p%rho); call free1(p%mass); call free1(p%press); call free1(p%sound)
      call free1(p%p_over_rho2); call free1(p%drho); call free1(p%visc_rate); call free1(p%rho_start)
      call free1(p%rwork)
      if (allocated(p%kind)) deallocate(p%kind)
      if (allocated(p%id)) deallocate(p%id)
      if (allocated(p%iwork)) deallocate(p%iwork)
      if (allocated(p%ghost)) deallocate(p%ghost)
      p%n = 0
      return
    end if
    p%vel_grad = 0; p%sps_tau = 0; p%sps_nl = 0; p%sps_resolved = 0; p%nu_t = 0; p%drag_acc = 0
    p%pos = 0; p%vel = 0; p%acc = 0; p%xsph = 0; p%vel_visc = 0; p%pos_start = 0; p%vel_start = 0
    p%rho = 0; p%mass = 0; p%press = 0; p%sound = 0; p%p_over_rho2 = 0; p%drho = 0
    p%visc_rate = 0; p%rho_start = 0; p%rwork = 0
    p%kind = kind_fluid
    p%id = [(i - 1, i = 1, n)]
    p%iwork = 0
    p%ghost = 0
    p%shift = 0
    p%pair_fields = 0
  contains

    subroutine free1(a)
      real(wp), allocatable, intent(inout) :: a(:)
      if (allocated(a)) deallocate(a)
    end subroutine free1

    subroutine free2(a)
      real(wp), allocatable, intent(inout) :: a(:, :)
      if (allocated(a)) deallocate(a)
    end subroutine free2
  end subroutine particles_alloc

  !> Reorders every per-particle array in place: new(k) = old(order(k)).
  subroutine particles_permute(p, order)
    type(particles_t), intent(inout) :: p
    integer, intent(in) :: order(:)

    call permute_vector(p%pos)
    call permute_vector(p%vel)
    call permute_vector(p%acc)
    call permute_vector(p%xsph)
    call permute_vector(p%vel_visc)
    call permute_vector(p%vel_grad)
    call permute_vector(p%sps_tau)
    call permute_vector(p%sps_nl)
    call permute_vector(p%sps_resolved)
    call permute_scalar(p%nu_t)
    call permute_scalar(p%drag_acc)
    call permute_vector(p%pos_start)
    call permute_vector(p%vel_start)
    call permute_scalar(p%rho)
    call permute_scalar(p%mass)
    call permute_scalar(p%press)
    call permute_scalar(p%sound)
    call permute_scalar(p%p_over_rho2)
    call permute_scalar(p%drho)
    call permute_scalar(p%visc_rate)
    call permute_scalar(p%rho_start)
    ! the shift of the last evaluation is consumed in its step, but a checkpoint keeps it: it
    ! follows its particle, so that the file is the same however the run was split
    call permute_vector(p%shift)
    call permute_int(p%kind)
    call permute_int(p%id)
    call permute_int(p%ghost)

  contains

    ! each permutation in two parallel sweeps through rwork (a gather, then a copy): the
    ! re-sort at every neighbour-list rebuild is otherwise a serial phase of the step
    subroutine permute_vector(a)
      real(wp), intent(inout) :: a(:,:)
      integer :: k, d, m
      m = size(a, 1)
      !$omp parallel do private(k, d)
      do k = 1, p%n
        do d = 1, m
          p%rwork(d + m * (k - 1)) = a(d, order(k))
        end do
      end do
      !$omp end parallel do
      !$omp parallel do private(k, d)
      do k = 1, p%n
        do d = 1, m
          a(d, k) = p%rwork(d + m * (k - 1))
        end do
      end do
      !$omp end parallel do
    end subroutine permute_vector

    subroutine permute_scalar(a)
      real(wp), intent(inout) :: a(:)
      integer :: k
      !$omp parallel do private(k)
      do k = 1, p%n
        p%rwork(k) = a(order(k))
      end do
      !$omp end parallel do
      !$omp parallel do private(k)
      do k = 1, p%n
        a(k) = p%rwork(k)
      end do
      !$omp end parallel do
    end subroutine permute_scalar

    subroutine permute_int(a)
      integer, intent(inout) :: a(:)
      integer :: k
      !$omp parallel do private(k)
      do k = 1, p%n
        p%iwork(k) = a(order(k))
      end do
      !$omp end parallel do
      !$omp parallel do private(k)
      do k = 1, p%n
        a(k) = p%iwork(k)
      end do
      !$omp end parallel do
    end subroutine permute_int
  end subroutine particles_permute

  !> Length of one particle's record (particles_pack): every per-particle array that
  !> particles_permute moves (the state, its rates and the start-of-step copy; not the scratch).
  pure integer function particles_record_size(dim) result(m)
    integer, intent(in) :: dim
    m = 7 * dim + 3 * dim * dim + 3 + 10 + 2 + (2 * dim + 1)
  end function particles_record_size

  !> Particle i's record into rec (integers stored exactly as reals), for the messages between
  !> ranks (sph_parallel). The field list is particles_permute's; a test pins the two together.
  pure subroutine particles_pack(p, i, rec)
    type(particles_t), intent(in) :: p
    integer, intent(in) :: i
    real(wp), intent(out) :: rec(:)
    integer :: d, dd, k
    d = p%dim
    dd = d * d
    k = 0
    rec(k + 1:k + d) = p%pos(:, i); k = k + d
    rec(k + 1:k + d) = p%vel(:, i); k = k + d
    rec(k + 1:k + d) = p%acc(:, i); k = k + d
    rec(k + 1:k + d) = p%xsph(:, i); k = k + d
    rec(k + 1:k + d) = p%vel_visc(:, i); k = k + d
    rec(k + 1:k + d) = p%pos_start(:, i); k = k + d
    rec(k + 1:k + d) = p%vel_start(:, i); k = k + d
    rec(k + 1:k + dd) = p%vel_grad(:, i); k = k + dd
    rec(k + 1:k + dd) = p%sps_tau(:, i); k = k + dd
    rec(k + 1:k + dd) = p%sps_nl(:, i); k = k + dd
    rec(k + 1:k + 3) = p%sps_resolved(:, i); k = k + 3
    rec(k + 1) = p%nu_t(i); rec(k + 2) = p%drag_acc(i); rec(k + 3) = p%rho(i); rec(k + 4) = p%mass(i)
    rec(k + 5) = p%press(i); rec(k + 6) = p%sound(i); rec(k + 7) = p%p_over_rho2(i); rec(k + 8) = p%drho(i)
    rec(k + 9) = p%visc_rate(i); rec(k + 10) = p%rho_start(i); k = k + 10
    rec(k + 1) = real(p%kind(i), wp); rec(k + 2) = real(p%id(i), wp); k = k + 2
    rec(k + 1:k + 2 * d + 1) = p%shift(:, i)
  end subroutine particles_pack

  !> The inverse of particles_pack: rec into particle i.
  pure subroutine particles_unpack(p, i, rec)
    type(particles_t), intent(inout) :: p
    integer, intent(in) :: i
    real(wp), intent(in) :: rec(:)
    integer :: d, dd, k
    d = p%dim
    dd = d * d
    k = 0
    p%pos(:, i) = rec(k + 1:k + d); k = k + d
    p%vel(:, i) = rec(k + 1:k + d); k = k + d
    p%acc(:, i) = rec(k + 1:k + d); k = k + d
    p%xsph(:, i) = rec(k + 1:k + d); k = k + d
    p%vel_visc(:, i) = rec(k + 1:k + d); k = k + d
    p%pos_start(:, i) = rec(k + 1:k + d); k = k + d
    p%vel_start(:, i) = rec(k + 1:k + d); k = k + d
    p%vel_grad(:, i) = rec(k + 1:k + dd); k = k + dd
    p%sps_tau(:, i) = rec(k + 1:k + dd); k = k + dd
    p%sps_nl(:, i) = rec(k + 1:k + dd); k = k + dd
    p%sps_resolved(:, i) = rec(k + 1:k + 3); k = k + 3
    p%nu_t(i) = rec(k + 1); p%drag_acc(i) = rec(k + 2); p%rho(i) = rec(k + 3); p%mass(i) = rec(k + 4)
    p%press(i) = rec(k + 5); p%sound(i) = rec(k + 6); p%p_over_rho2(i) = rec(k + 7); p%drho(i) = rec(k + 8)
    p%visc_rate(i) = rec(k + 9); p%rho_start(i) = rec(k + 10); k = k + 10
    p%kind(i) = nint(rec(k + 1)); p%id(i) = nint(rec(k + 2)); k = k + 2
    p%shift(:, i) = rec(k + 1:k + 2 * d + 1)
  end subroutine particles_unpack

  !> Length of the record a halo copy needs between rebuilds (neighbour_pack).
  pure integer function neighbour_record_size(dim) result(m)
    integer, intent(in) :: dim
    m = 2 * dim + 3 * dim * dim + 5
  end function neighbour_record_size

  !> What a halo copy must hold as the neighbour of an owned particle, for the refresh at the
  !> start of a force evaluation and before the density filters (sph_parallel): what the pair
  !> loops read of a neighbour (position, velocity, density, P/rho^2, sound speed, eddy viscosity,
  !> the SPS stresses) and what its per-particle set-up before them derives those from (pressure
  !> for the pressure split, the velocity gradient for the strain rate the modified SPS averages);
  !> mass, kind and id never change. The rest of a copy's record (start-of-step state, rates) is its owner's
  !> business: a copy has no list, its own integration is discarded, and a rebuild sends the whole
  !> record (particles_pack). The wall velocities follow separately (after they are computed).
  pure subroutine neighbour_pack(p, i, rec)
    type(particles_t), intent(in) :: p
    integer, intent(in) :: i
    real(wp), intent(out) :: rec(:)
    integer :: d, dd, k
    d = p%dim
    dd = d * d
    k = 0
    rec(k + 1:k + d) = p%pos(:, i); k = k + d
    rec(k + 1:k + d) = p%vel(:, i); k = k + d
    rec(k + 1:k + dd) = p%vel_grad(:, i); k = k + dd
    rec(k + 1:k + dd) = p%sps_tau(:, i); k = k + dd
    rec(k + 1:k + dd) = p%sps_nl(:, i); k = k + dd
    rec(k + 1) = p%nu_t(i); rec(k + 2) = p%rho(i); rec(k + 3) = p%press(i); rec(k + 4) = p%sound(i)
    rec(k + 5) = p%p_over_rho2(i)
  end subroutine neighbour_pack

  !> The inverse of neighbour_pack.
  pure subroutine neighbour_unpack(p, i, rec)
    type(particles_t), intent(inout) :: p
    integer, intent(in) :: i
    real(wp), intent(in) :: rec(:)
    integer :: d, dd, k
    d = p%dim
    dd = d * d
    k = 0
    p%pos(:, i) = rec(k + 1:k + d); k = k + d
    p%vel(:, i) = rec(k + 1:k + d); k = k + d
    p%vel_grad(:, i) = rec(k + 1:k + dd); k = k + dd
    p%sps_tau(:, i) = rec(k + 1:k + dd); k = k + dd
    p%sps_nl(:, i) = rec(k + 1:k + dd); k = k + dd
    p%nu_t(i) = rec(k + 1); p%rho(i) = rec(k + 2); p%press(i) = rec(k + 3); p%sound(i) = rec(k + 4)
    p%p_over_rho2(i) = rec(k + 5)
  end subroutine neighbour_unpack

end module sph_particles
