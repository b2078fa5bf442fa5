!> Smoothing kernels with compact support 2h: cubic spline and Wendland C2, 2D and 3D.
!>
!> W(q), q = r/h, with exact normalisation constants:
!>   cubic spline (Monaghan & Lattanzio 1985): a = 10/(7 pi h^2) in 2D, 1/(pi h^3) in 3D;
!>   Wendland C2 (Wendland 1995): a = 7/(4 pi h^2) in 2D, 21/(16 pi h^3) in 3D.
!> Both return F = (1/r) dW/dr so that grad_a W_ab = F r_ab.
module sph_kernels
  use sph_kinds, only: wp, pi, errmsg_len
  use sph_options, only: kernel_cubic, kernel_wendland
  use, intrinsic :: ieee_arithmetic, only: ieee_value, ieee_quiet_nan
  implicit none
  private
  public :: kernel_t, kernel_init, kernel_eval

  !> Kernel constants, computed once per run.
  type kernel_t
    integer :: kind = kernel_wendland
    integer :: dim = 2
    real(wp) :: h = 0.0_wp
    real(wp) :: inv_h = 0.0_wp
    real(wp) :: support2 = 0.0_wp   !< (2h)^2
    real(wp) :: a_w = 0.0_wp        !< normalisation constant of W
    real(wp) :: a_f = 0.0_wp        !< a_w / h^2, the constant of F
    real(wp) :: w0 = 0.0_wp         !< W(0), the self contribution
  end type kernel_t

  interface
    !> W and F = (1/r) dW/dr at q = r/h < 2 for the kernel ker%kind (specialised per kernel:
    !> the generated sph_kernels_specialised.f90, from sph_kernel_shape_body.inc).
    pure module subroutine kernel_shape(ker, q, w, f)
      type(kernel_t), intent(in) :: ker
      real(wp), intent(in) :: q
      real(wp), intent(out) :: w, f
    end subroutine kernel_shape
  end interface

contains

  !> Sets the constants of kernel `kind` in `dim` dimensions for smoothing length h.
  subroutine kernel_init(ker, kind, dim, h, ierr, errmsg, upstream_constants)
    type(kernel_t), intent(out) :: ker
    integer, intent(in) :: kind, dim
    real(wp), intent(in) :: h
    !> 2D Wendland with upstream SPHysics' truncated constants W = 0.557/h^2 (...),
    !> F = -2.7852/h^4 (1 - q/2)^3 instead of 7/(4 pi) and 35/(4 pi) (quirk 1)
    logical, intent(in), optional :: upstream_constants
    integer, intent(out) :: ierr
    character(len=errmsg_len), intent(out) :: errmsg
    real(wp) :: w, f

    ierr = 0
    errmsg = ''
    if (kind /= kernel_cubic .and. kind /= kernel_wendland) then
      ierr = 1; write (errmsg, '(a,i0,a)') 'invalid option kernel = ', kind, ': must be 1 (cubic) or 2 (wendland)'
      return
    end if
    if (dim /= 2 .and. dim /= 3) then
      ierr = 1; write (errmsg, '(a,i0,a)') 'invalid option dim = ', dim, ': must be 2 or 3'
      return
    end if
    if (.not. (h > 0.0_wp)) then
      ierr = 1; write (errmsg, '(a,es12.5,a)') 'invalid option h = ', h, ': must be > 0'
      return
    end if
    ker%kind = kind
    ker%dim = dim
    ker%h = h
    ker%inv_h = 1.0_wp / h
    ker%support2 = 4.0_wp * h * h
    select case (kind)
    case (kernel_cubic)
      if (dim == 2) then
        ker%a_w = 10.0_wp / (7.0_wp * pi * h**2)
      else
        ker%a_w = 1.0_wp / (pi * h**3)
      end if
    case (kernel_wendland)
      if (dim == 2) then
        ker%a_w = 7.0_wp / (4.0_wp * pi * h**2)
      else
        ker%a_w = 21.0_wp / (16.0_wp * pi * h**3)
      end if
    end select
    ker%a_f = ker%a_w / h**2
    if (present(upstream_constants)) then
      if (upstream_constants .and. kind == kernel_wendland .and. dim == 2) then
        ker%a_w = 0.557_wp / h**2
        ker%a_f = 2.7852_wp / (5.0_wp * h**4)   ! f = -5 a_f t^3 = -2.7852/h^4 t^3
      end if
    end if
    call kernel_shape(ker, 0.0_wp, w, f)
    ker%w0 = w
  end subroutine kernel_init

  !> W and F = (1/r) dW/dr at distance r (zero outside the support).
  pure subroutine kernel_eval(ker, r, w, f)
    type(kernel_t), intent(in) :: ker
    real(wp), intent(in) :: r
    real(wp), intent(out) :: w, f
    real(wp) :: q

    q = r * ker%inv_h
    if (q >= 2.0_wp) then
      w = 0.0_wp
      f = 0.0_wp
      return
    end if
    call kernel_shape(ker, q, w, f)
  end subroutine kernel_eval

end module sph_kernels
