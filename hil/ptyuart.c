/* The master's UART on our own pseudo-terminal, bytes paced at the baud. */
#include <errno.h>
#include <fcntl.h>
#include <pty.h>
#include <string.h>
#include <termios.h>
#include <unistd.h>

#include <sim_cycle_timers.h>

#include "ptyuart.h"

DEFINE_FIFO(uint16_t, uart_fifo);

#define UCSRC_UPM 0x30		/* UPMn1:0, parity mode (0 = none) */
#define START_BITS 1u
#define STOP_BITS 1u		/* plus USBS */
/* Bit time in clock cycles per (UBRR + 1): asynchronous normal / U2X. */
#define CYCLES_NORMAL 16u
#define CYCLES_U2X 8u

static void make_raw(int fd)
{
	struct termios t;

	if (tcgetattr(fd, &t))
		return;
	cfmakeraw(&t);
	/* A pty has no line speed; the termios value only informs the host.
	 * The byte clock below paces at the firmware's UBRR. */
	cfsetispeed(&t, B115200);
	cfsetospeed(&t, B115200);
	tcsetattr(fd, TCSANOW, &t);
}

/* A raw, non-blocking pty and the symlink `p->link` ("" = none) to its slave
 * side; 0 on success (the fds -1 on failure). */
static int open_linked(hil_pty_t *p)
{
	char *name;

	if (openpty(&p->mfd, &p->sfd, NULL, NULL, NULL)) {
		perror("hil: openpty");
		p->mfd = p->sfd = -1;
		return -1;
	}
	/* Raw on both ends: no echo of the host's bytes back to it. */
	make_raw(p->sfd);
	make_raw(p->mfd);
	fcntl(p->mfd, F_SETFL, fcntl(p->mfd, F_GETFL) | O_NONBLOCK);
	fcntl(p->mfd, F_SETFD, FD_CLOEXEC);
	fcntl(p->sfd, F_SETFD, FD_CLOEXEC);
	name = ttyname(p->sfd);
	if (!name) {
		perror("hil: ttyname");
		return -1;
	}
	snprintf(p->slave, sizeof(p->slave), "%s", name);
	if (p->link[0]) {
		unlink(p->link);
		if (symlink(p->slave, p->link)) {
			perror(p->link);
			return -1;
		}
	}
	return 0;
}

int pty_open(hil_pty_t *p, const char *link)
{
	memset(p, 0, sizeof(*p));
	if (link && *link)
		snprintf(p->link, sizeof(p->link), "%s", link);
	return open_linked(p);
}

static void uart_out(avr_irq_t *irq, uint32_t value, void *param)
{
	hil_pty_t *p = param;

	(void)irq;
	if (p->out_len == PTY_BUF) {
		/* Nobody reads: drop the oldest half, like a line nobody
		 * listens to. */
		memmove(p->out, p->out + PTY_BUF / 2, PTY_BUF / 2);
		p->out_len = PTY_BUF / 2;
	}
	p->out[p->out_len++] = (uint8_t)value;
	p->tx_bytes++;
}

/* simavr 1.6 times a UART byte without U2X and with a parity bit whether
 * enabled or not: at U2X, 115200 baud runs at 53 kbaud. Put the exact byte
 * time (start + data + parity + stop bits, UBRR and U2X) back. */
static void fix_baud(hil_pty_t *p)
{
	static const uint8_t data_bits[8] = { 5, 6, 7, 8, 8, 8, 8, 9 };
	avr_t *avr = p->core->avr;
	avr_uart_t *u = p->uart;
	uint32_t ubrr = avr_regbit_get(avr, u->ubrrl) |
			((uint32_t)avr_regbit_get(avr, u->ubrrh) << 8);
	uint32_t div = avr_regbit_get(avr, u->u2x) ? CYCLES_U2X :
		       CYCLES_NORMAL;
	uint8_t ucsz = avr_regbit_get(avr, u->ucsz) |
		       (uint8_t)(avr_regbit_get(avr, u->ucsz2) << 2);
	uint8_t parity = u->r_ucsrc && (avr->data[u->r_ucsrc] & UCSRC_UPM);
	uint32_t bits = START_BITS + data_bits[ucsz & 7] + (parity ? 1u : 0u) +
			STOP_BITS + avr_regbit_get(avr, u->usbs);

	u->cycles_per_byte = (avr_cycle_count_t)div * (ubrr + 1) * bits;
}

static avr_cycle_count_t byte_cycles(hil_pty_t *p)
{
	fix_baud(p);
	return p->uart->cycles_per_byte;
}

/* The wire's byte clock: one byte into the UART per byte time, so byte k of
 * a burst is received (k + 1) byte times after the burst started. */
static avr_cycle_count_t feed(avr_t *avr, avr_cycle_count_t when,
			      void *param)
{
	hil_pty_t *p = param;
	avr_cycle_count_t bc = byte_cycles(p);

	if (!p->in_len) {
		p->feeding = 0;
		return 0;
	}
	/* Bytes that arrive before the firmware enabled its receiver are
	 * held, not lost: the host opened the port before "power on". */
	if (!avr_regbit_get(avr, p->uart->rxen) ||
	    uart_fifo_isfull(&p->uart->input)) {
		p->rx_held++;
		return when + bc;
	}
	avr_raise_irq(p->rx_irq, p->in[p->in_head]);
	p->in_head = (p->in_head + 1) % PTY_BUF;
	p->in_len--;
	p->rx_bytes++;
	p->rx_done_ns = hil_ns(p->core, when + bc);
	if (!p->in_len) {
		p->feeding = 0;
		return 0;
	}
	return when + bc;
}

int pty_attach(hil_pty_t *p, hil_core_t *core, char uart)
{
	avr_t *avr = core->avr;

	for (avr_io_t *io = avr->io_port; io; io = io->next)
		if (io->kind && !strcmp(io->kind, "uart") &&
		    ((avr_uart_t *)io)->name == uart)
			p->uart = (avr_uart_t *)io;
	if (!p->uart) {
		fprintf(stderr, "hil: %s has no UART%c\n", core->name, uart);
		return -1;
	}
	p->core = core;
	p->rx_irq = avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ(uart),
				  UART_IRQ_INPUT);
	avr_irq_register_notify(avr_io_getirq(avr,
		AVR_IOCTL_UART_GETIRQ(uart), UART_IRQ_OUTPUT), uart_out, p);
	return 0;
}

/* The cable pulled: both ends of the pty closed (the host's reads fail, as
 * on a USB adapter unplugged), the symlink gone, the bytes on the wire lost.
 * The UART stays attached: the firmware sees a silent line. */
void pty_unplug(hil_pty_t *p)
{
	if (p->mfd < 0)
		return;
	close(p->mfd);
	close(p->sfd);
	p->mfd = p->sfd = -1;
	if (p->link[0])
		unlink(p->link);
	p->in_head = p->in_len = p->out_len = 0;
}

/* The cable back: a fresh pty at the same symlink; 0 on success. */
int pty_plug(hil_pty_t *p)
{
	return p->mfd >= 0 ? 0 : open_linked(p);
}

void pty_pump(hil_pty_t *p)
{
	avr_t *avr = p->core->avr;

	if (p->mfd < 0) /* unplugged: nothing moves either way */
		return;
	fix_baud(p);
	while (p->out_len) {
		ssize_t n = write(p->mfd, p->out, p->out_len);

		if (n <= 0)
			break;
		memmove(p->out, p->out + n, p->out_len - (size_t)n);
		p->out_len -= (uint32_t)n;
	}
	while (p->in_len < PTY_BUF) {
		uint32_t tail = (p->in_head + p->in_len) % PTY_BUF;
		uint32_t room = PTY_BUF - p->in_len;
		ssize_t n;

		if (room > PTY_BUF - tail)
			room = PTY_BUF - tail;
		n = read(p->mfd, p->in + tail, room);
		if (n <= 0)
			break;
		p->in_len += (uint32_t)n;
	}
	if (p->in_len && !p->feeding) {
		p->feeding = 1;
		avr_cycle_timer_register(avr, 1, feed, p);
	}
}

void pty_unlink(hil_pty_t *p)
{
	if (p->link[0])
		unlink(p->link);
}
