/* HIL harness: one ATmega128 and six ATmega8 in lockstep, SPI, pty, I/O. */
#include <errno.h>
#include <getopt.h>
#include <signal.h>
#include <stdlib.h>
#include <string.h>
#include <sys/prctl.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>

#include <sim_cycle_timers.h>

#include "hil.h"
#include "ptyuart.h"

#define VERSION 1
/* Pulses older than this count as "no pulse" (three 20 ms frames). */
#define STALE_NS 60000000ll
/* Option defaults and bounds (docs/hil.md). */
#define DEFAULT_QUANTUM_US 5
#define MAX_QUANTUM_US 50
#define DEFAULT_SYNC_US 10000
#define DEFAULT_POT_MV 2500	/* mid-travel at a 5 V supply */
/* The pty is read and written every PUMP_NS of simulated time: a host's
 * bytes wait at most that long before they enter the UART's byte clock. */
#define PUMP_NS 1000000ll
/* --max-speed: sleep only when this far ahead of the wall clock. */
#define PACE_SLACK_S 0.0005
/* Coupled, a signalled harness waits this long for its host's Q. */
#define QUIT_GRACE_S 3
/* halted: bit 0 the master, bit 1 + i leg i. */
#define HALT_MASTER 1u
#define HALT_LEG(i) (2u << (i))
/* An S line: pot_mv[18], the switch mask, then the body signals. */
#define S_SWITCHES RP_NUM_SERVOS
#define S_BODY (S_SWITCHES + 1)
#define S_FIELDS (S_BODY + HIL_BODY_SIGNALS)

static hil_sim_t sim;
static hil_pty_t pty;

typedef struct {
	const char *master, *legs[RP_NUM_LEGS], *board, *link, *run_dir;
	int nleg_elfs;
	long quantum_us, sync_us;
	double duration_s, max_speed;
	int free_run;
	int spi_simavr;
	long pot_mv;
} opts_t;

static void usage(FILE *f)
{
	fprintf(f,
"usage: hil-harness --master ELF --leg ELF [--leg ELF ...] --board FILE\n"
"                   [--run-dir DIR | --pty-link PATH] [--legs N]\n"
"                   [--quantum-us US] [--sync-us US] [--duration S]\n"
"                   [--max-speed X] [--free-run [--pot-mv MV]]\n"
"                   [--spi-simavr] [--swap-cs A,B] [--dead-leg N ...]\n"
"Runs the master and the legs in lockstep. The master's UART is a pty\n"
"(DIR/tty links to it). Coupled mode (default) talks the line protocol of\n"
"docs/hil.md on stdin/stdout: one T line per sync period, then waits for\n"
"an S line (sensor inputs) or Q (quit). SPI bytes take 8 SCK periods as\n"
"on the chip; --spi-simavr keeps simavr's fixed 100 us per byte.\n"
"Faults for bring-up tests: --swap-cs A,B wires legs A and B to each\n"
"other's chip select; --dead-leg N leaves leg N's controller silent.\n");
}

static double wall_s(void)
{
	struct timespec t;

	clock_gettime(CLOCK_MONOTONIC, &t);
	return (double)t.tv_sec + t.tv_nsec * 1e-9;
}

static avr_cycle_count_t quantum_end(avr_t *avr, avr_cycle_count_t when,
				     void *param)
{
	(void)avr;
	(void)when;
	(void)param;
	return 0;
}

static uint32_t halted;

/* Runs one core up to simulated time t. A timer at the quantum end bounds
 * the sleep of an idle core, so it wakes in time for the next SPI byte. */
static void run_core(hil_core_t *c, int64_t t, uint32_t bit)
{
	avr_t *avr = c->avr;
	avr_cycle_count_t target = hil_cycles(c, t);

	if (avr->cycle >= target)
		return;
	if (avr->state == cpu_Done || avr->state == cpu_Crashed) {
		if (!(halted & bit))
			fprintf(stderr, "hil: %s %s at %.6f s\n", c->name,
				avr->state == cpu_Done ? "stopped" :
				"crashed", (double)t * 1e-9);
		halted |= bit;
		avr->cycle = target;
		return;
	}
	avr_cycle_timer_register(avr, target - avr->cycle, quantum_end, c);
	while (avr->cycle < target && avr->state != cpu_Done &&
	       avr->state != cpu_Crashed)
		avr->run(avr);
}

static void send_report(int fd, double wall0)
{
	char buf[2048];
	int n = snprintf(buf, sizeof(buf), "T %lld",
			 (long long)(sim.now_ns / NS_PER_US));

	for (int i = 0; i < RP_NUM_SERVOS; i++)
		n += snprintf(buf + n, sizeof(buf) - n, " %.3f",
			      pwm_width(&sim, i, STALE_NS));
	for (int i = 0; i < RP_NUM_SERVOS; i++) {
		int leg = i / RP_JOINTS_PER_LEG, joint = i % RP_JOINTS_PER_LEG;
		int64_t c = leg < sim.nlegs ?
			sim.leg[leg].pwm[joint].changed_ns : -1;

		n += snprintf(buf + n, sizeof(buf) - n, " %lld",
			      (long long)(c < 0 ? -1 : c / NS_PER_US));
	}
	n += snprintf(buf + n, sizeof(buf) - n,
		      " %lld halted=0x%02x spi=%u unrouted=%u contention=%u"
		      " rxb=%llu txb=%llu held=%llu byte_cycles=%llu"
		      " wall_us=%lld\n",
		      (long long)(pty.rx_bytes ? pty.rx_done_ns / NS_PER_US
						: -1),
		      halted, sim.spi_bytes, sim.spi_unrouted,
		      sim.spi_contention, (unsigned long long)pty.rx_bytes,
		      (unsigned long long)pty.tx_bytes,
		      (unsigned long long)pty.rx_held,
		      (unsigned long long)pty.uart->cycles_per_byte,
		      (long long)((wall_s() - wall0) * 1e6));
	if (write(fd, buf, (size_t)n) != n)
		exit(0);
}

/* S pot_mv[18] switches ax_mv ay_mv gz_mv (after any U: unplug the serial
 * line, P: plug it back); returns 1 to go on, 0 to quit. */
static int read_inputs(FILE *in)
{
	char line[1024], *p, *end;
	long v[S_FIELDS];

	for (;;) {
		if (!fgets(line, sizeof(line), in))
			return 0;
		if (line[0] == 'Q')
			return 0;
		if (line[0] == 'S')
			break;
		if (line[0] == 'U') { /* the serial cable pulled */
			pty_unplug(&pty);
			continue;
		}
		if (line[0] == 'P') { /* and put back */
			if (pty_plug(&pty))
				return 0;
			continue;
		}
		fprintf(stderr, "hil: bad control line: %s", line);
	}
	p = line + 1;
	for (int i = 0; i < S_FIELDS; i++) {
		v[i] = strtol(p, &end, 10);
		if (end == p) {
			fprintf(stderr, "hil: short S line\n");
			return 0;
		}
		p = end;
	}
	for (int i = 0; i < sim.nlegs; i++) {
		for (int j = 0; j < RP_JOINTS_PER_LEG; j++)
			if (sim.board.pot_adc[j] >= 0)
				sim.leg[i].adc_mv[sim.board.pot_adc[j]] =
					(uint16_t)v[i * RP_JOINTS_PER_LEG + j];
		int closed = (int)((v[S_SWITCHES] >> i) & 1);

		if (((sim.foot_closed >> i) & 1) != closed)
			set_foot(&sim, i, closed);
	}
	for (int k = 0; k < HIL_BODY_SIGNALS; k++)
		if (sim.board.body_adc[k] >= 0)
			sim.master.adc_mv[sim.board.body_adc[k]] =
				(uint16_t)v[S_BODY + k];
	return 1;
}

static int coupled;

/* A stopping stack signals the whole process group: coupled, the harness
 * lets its host finish (Q) and only exits by itself QUIT_GRACE_S later. */
static void on_signal(int sig)
{
	if (coupled && sig != SIGALRM) {
		coupled = 0;
		alarm(QUIT_GRACE_S);
		return;
	}
	pty_unlink(&pty);
	_exit(0);
}

/* --swap-cs A,B: legs A and B (0..5) on each other's chip select. */
static int swap_cs(const char *arg)
{
	int a, b, t;

	if (sscanf(arg, "%d,%d", &a, &b) != 2 || a < 0 || b < 0 ||
	    a >= RP_NUM_LEGS || b >= RP_NUM_LEGS || a == b)
		return -1;
	t = sim.cs_of[a];
	sim.cs_of[a] = sim.cs_of[b];
	sim.cs_of[b] = t;
	return 0;
}

static int parse(int argc, char **argv, opts_t *o)
{
	static const struct option lo[] = {
		{ "master", 1, 0, 'm' }, { "leg", 1, 0, 'l' },
		{ "board", 1, 0, 'b' }, { "pty-link", 1, 0, 'p' },
		{ "run-dir", 1, 0, 'r' }, { "legs", 1, 0, 'n' },
		{ "quantum-us", 1, 0, 'q' }, { "sync-us", 1, 0, 's' },
		{ "duration", 1, 0, 'd' }, { "max-speed", 1, 0, 'x' },
		{ "free-run", 0, 0, 'f' }, { "pot-mv", 1, 0, 'v' },
		{ "spi-simavr", 0, 0, 'S' },
		{ "swap-cs", 1, 0, 'w' }, { "dead-leg", 1, 0, 'D' },
		{ "help", 0, 0, 'h' }, { 0, 0, 0, 0 },
	};
	int c;

	memset(o, 0, sizeof(*o));
	o->quantum_us = DEFAULT_QUANTUM_US;
	o->sync_us = DEFAULT_SYNC_US;
	o->pot_mv = DEFAULT_POT_MV;
	sim.nlegs = RP_NUM_LEGS;
	for (int i = 0; i < RP_NUM_LEGS; i++)
		sim.cs_of[i] = i;
	while ((c = getopt_long(argc, argv, "h", lo, NULL)) != -1) {
		switch (c) {
		case 'm': o->master = optarg; break;
		case 'l':
			if (o->nleg_elfs == RP_NUM_LEGS)
				return -1;
			o->legs[o->nleg_elfs++] = optarg;
			break;
		case 'b': o->board = optarg; break;
		case 'p': o->link = optarg; break;
		case 'r': o->run_dir = optarg; break;
		case 'n': sim.nlegs = atoi(optarg); break;
		case 'q': o->quantum_us = atol(optarg); break;
		case 's': o->sync_us = atol(optarg); break;
		case 'd': o->duration_s = atof(optarg); break;
		case 'x': o->max_speed = atof(optarg); break;
		case 'f': o->free_run = 1; break;
		case 'S': o->spi_simavr = 1; break;
		case 'v': o->pot_mv = atol(optarg); break;
		case 'w':
			if (swap_cs(optarg))
				return -1;
			break;
		case 'D': {
			int n = atoi(optarg);

			if (n < 0 || n >= RP_NUM_LEGS)
				return -1;
			sim.dead_legs |= (uint8_t)(1u << n);
			break;
		}
		case 'h': usage(stdout); exit(0);
		default: return -1;
		}
	}
	if (!o->master || !o->board || (sim.nlegs && !o->nleg_elfs) ||
	    sim.nlegs < 0 || sim.nlegs > RP_NUM_LEGS || o->quantum_us < 1 ||
	    o->quantum_us > MAX_QUANTUM_US || o->sync_us < o->quantum_us)
		return -1;
	return 0;
}

/* simavr prints on stdout: coupled, stdout keeps only the control lines.
 * Returns the control descriptor, -1 when free running. */
static int take_stdout(const opts_t *o)
{
	int ctl;

	if (o->free_run)
		return -1;
	ctl = dup(1);
	dup2(2, 1);
	coupled = 1;
	return ctl;
}

static void install_signals(void)
{
	prctl(PR_SET_PDEATHSIG, SIGTERM);
	signal(SIGTERM, on_signal);
	signal(SIGINT, on_signal);
	signal(SIGALRM, on_signal);
	signal(SIGPIPE, SIG_IGN);
}

/* The pty's symlink: --pty-link, else DIR/tty of --run-dir, else none. */
static void link_path(const opts_t *o, char *link, size_t size)
{
	if (o->run_dir) {
		mkdir(o->run_dir, 0755);
		if (!o->link)
			snprintf(link, size, "%s/tty", o->run_dir);
	}
	if (o->link)
		snprintf(link, size, "%s", o->link);
}

/* Loads the master and the legs and wires them as the board file says. */
static int wire_cores(const opts_t *o)
{
	const hil_board_t *b = &sim.board;

	strcpy(sim.master.name, "master");
	sim.master.index = -1;
	sim.master.sim = &sim;
	if (wire_core(&sim.master, o->master, b->master_mcu, b->master_hz,
		      b->vcc_mv))
		return -1;
	for (int i = 0; i < sim.nlegs; i++) {
		hil_core_t *l = &sim.leg[i];
		const char *elf = o->legs[i < o->nleg_elfs ? i : 0];

		snprintf(l->name, sizeof(l->name), "leg%d", i);
		l->index = i;
		l->sim = &sim;
		if (wire_core(l, elf, b->leg_mcu, b->leg_hz, b->vcc_mv))
			return -1;
		for (int j = 0; j < RP_JOINTS_PER_LEG; j++)
			if (b->pot_adc[j] >= 0)
				l->adc_mv[b->pot_adc[j]] = (uint16_t)o->pot_mv;
	}
	wire_spi(&sim, !o->spi_simavr);
	wire_legs(&sim);
	wire_body(&sim);
	return 0;
}

static void hello(int ctl, const opts_t *o, const char *link)
{
	if (ctl >= 0)
		dprintf(ctl, "HELLO %d pty=%s link=%s quantum_us=%ld "
			"sync_us=%ld legs=%d master_hz=%u leg_hz=%u\n",
			VERSION, pty.slave, link[0] ? link : "-",
			o->quantum_us, o->sync_us, sim.nlegs,
			sim.master.avr->frequency,
			sim.nlegs ? sim.leg[0].avr->frequency : 0);
	else
		fprintf(stderr, "hil: pty %s%s%s\n", pty.slave,
			link[0] ? " -> " : "", link);
}

/* Services the pty; with --max-speed, waits for the wall clock. */
static void pump(const opts_t *o, double wall0)
{
	double ahead;

	pty_pump(&pty);
	if (o->max_speed <= 0)
		return;
	ahead = sim.now_ns * 1e-9 / o->max_speed - (wall_s() - wall0);
	if (ahead > PACE_SLACK_S)
		usleep((useconds_t)(ahead * 1e6));
}

/* The lockstep loop: quanta of all cores, the pty, the control lines. */
static void run(const opts_t *o, int ctl, FILE *in, double wall0)
{
	int64_t q = o->quantum_us * NS_PER_US, sync = o->sync_us * NS_PER_US;
	int64_t next_sync = 0, next_pump = 0;
	int64_t end_ns = (int64_t)(o->duration_s * 1e9);

	for (;;) {
		if (sim.now_ns >= next_pump) {
			pump(o, wall0);
			next_pump += PUMP_NS;
		}
		if (ctl >= 0 && sim.now_ns >= next_sync) {
			send_report(ctl, wall0);
			if (!read_inputs(in))
				break;
			next_sync += sync;
		}
		if (end_ns && sim.now_ns >= end_ns)
			break;
		sim.now_ns += q;
		run_core(&sim.master, sim.now_ns, HALT_MASTER);
		for (int i = 0; i < sim.nlegs; i++)
			run_core(&sim.leg[i], sim.now_ns, HALT_LEG(i));
	}
}

static void bye(int ctl, double wall0)
{
	double w = wall_s() - wall0;
	char buf[512];
	int n = snprintf(buf, sizeof(buf),
		"BYE sim_s=%.6f wall_s=%.6f speed=%.4f halted=0x%02x "
		"spi=%u unrouted=%u contention=%u rxb=%llu txb=%llu\n",
		sim.now_ns * 1e-9, w, w > 0 ? sim.now_ns * 1e-9 / w : 0,
		halted, sim.spi_bytes, sim.spi_unrouted,
		sim.spi_contention, (unsigned long long)pty.rx_bytes,
		(unsigned long long)pty.tx_bytes);

	if (write(ctl >= 0 ? ctl : 2, buf, (size_t)n) < 0)
		return;		/* the host is gone: nobody to tell */
}

int main(int argc, char **argv)
{
	opts_t o;
	char link[PATH_MAX] = "";
	int ctl;
	double wall0;

	if (parse(argc, argv, &o)) {
		usage(stderr);
		return 2;
	}
	board_defaults(&sim.board);
	if (board_load(&sim.board, o.board))
		return 2;
	ctl = take_stdout(&o);
	install_signals();
	link_path(&o, link, sizeof(link));
	if (wire_cores(&o))
		return 1;
	if (pty_open(&pty, link) ||
	    pty_attach(&pty, &sim.master, sim.board.master_uart))
		return 1;
	hello(ctl, &o, link);
	wall0 = wall_s();
	run(&o, ctl, stdin, wall0);
	bye(ctl, wall0);
	pty_unlink(&pty);
	/* Trap 7: exit rather than tearing the cores down. */
	_exit(0);
}
