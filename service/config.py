"""Service settings: each one has a default, a ``RAYDUFF_*`` environment variable and a flag.

Precedence: command-line flag > environment variable > default. :func:`Settings.from_env`
reads the environment; :meth:`Settings.with_overrides` applies flags (``None`` = not given).

The settings are a pydantic-settings model: the library reads the ``RAYDUFF_*`` variables
(empty ones count as not set) and converts and bounds each value; this module only words its
refusal, one ``<name>: <reason>`` per bad setting (:class:`SettingsError`), because a container
log shows that line and nothing else. Secrets (the token, the storage options that may hold
object-store credentials) are :class:`~pydantic.SecretStr`: no repr, log or error shows them.
"""

from __future__ import annotations

import ipaddress
import json
import os
from pathlib import Path
from typing import Any, Mapping, get_args

from annotated_types import Ge, Le
from dask.utils import parse_timedelta
from pydantic import Field, SecretStr, ValidationError, ValidationInfo, field_validator, model_validator
from pydantic.fields import FieldInfo
from pydantic_settings import BaseSettings, EnvSettingsSource, SettingsConfigDict
from pydantic_settings.sources.utils import parse_env_vars

from service.dask_tls import missing_client_tls
from service.users import load_users

__all__ = ["Settings", "SettingsError", "ENV_PREFIX"]

ENV_PREFIX = "RAYDUFF_"

#: The values of ``job_visibility``.
VISIBILITIES = ("private", "lab")
#: The clusters the service starts itself (``--cluster``); any other value is a scheduler address.
CLUSTER_KINDS = ("local", "slurm", "pbs", "kubernetes")


class SettingsError(ValueError):
    """Bad settings: ``problems`` lists ``(name, reason)``, one a bad setting; the message is one
    line (``workers: must be >= 1``, several joined by ``; ``), which ``rayduff serve`` prints."""

    def __init__(self, problems: list[tuple[str, str]]):
        self.problems = problems
        super().__init__("; ".join(f"{name}: {reason}" for name, reason in problems))


class Settings(BaseSettings):
    # hide_input_in_errors: a refused secret stays out of pydantic's own error text as well
    model_config = SettingsConfigDict(env_prefix=ENV_PREFIX, env_ignore_empty=True, frozen=True, extra="forbid",
                                      hide_input_in_errors=True)

    data_dir: str = Field("./rayduff-data", description="folder of the ledger (and of the stores unless --store-root)")
    store_root: str | None = Field(None, description="where job stores go: a path or fsspec URL (default DATA_DIR/jobs)")
    host: str = Field("127.0.0.1", description="interface the API binds to")
    port: int = Field(8000, ge=0, le=65535, description="API port")
    scheduler: str | None = Field(None, description="address of an existing dask scheduler (tcp://HOST:8786, or "
                                                    "tls://HOST:8786 with dask's TLS configuration: service/dask_tls.py); "
                                                    "an alias of --cluster ADDRESS")
    cluster: str = Field("local", description=(
        "where the dask workers come from (service/clusters.py, docs/clusters.md): local (an embedded "
        "LocalCluster), a scheduler address (tcp://HOST:8786), slurm or pbs (dask-jobqueue, extra rayduff[hpc]), "
        "kubernetes (dask-kubernetes' operator, extra rayduff[kubernetes]); each but local is configured by "
        "its library's own dask config (jobqueue.slurm, jobqueue.pbs, kubernetes)"))
    adapt_minimum: int | None = Field(None, ge=0, description=(
        "fewest workers of an adaptive cluster (local, slurm, pbs, kubernetes): with ADAPT_MAXIMUM the "
        "cluster grows with the queued work and shrinks when idle (dask's adapt); not set: 0"))
    adapt_maximum: int | None = Field(None, ge=1, description=(
        "most workers of an adaptive cluster; not set: a fixed cluster (local: WORKERS processes)"))
    worker_lifetime: str | None = Field(None, description=(
        "a started worker ends gracefully after this long (dask's --lifetime: 55m, 1h), its tasks "
        "moved to others: set it below a batch system's walltime; local workers are restarted"))
    worker_lifetime_stagger: str | None = Field(None, description=(
        "random spread of WORKER_LIFETIME (dask's --lifetime-stagger: 5m), so workers do not all end at once"))
    workers: int = Field(2, ge=1, description="worker processes of the embedded LocalCluster")
    threads_per_worker: int = Field(1, ge=1, description="threads per embedded worker process")
    worker_nice: int = Field(10, ge=0, le=19, description=(
        "CPU niceness (0..19) the dask worker processes are lowered to, so that on a machine they "
        "share with the API a status request gets a core at once; 0 leaves them as they are (applied by a "
        "worker plugin to every worker of the cluster, embedded or at --scheduler)"))
    max_points: int = Field(1_000_000, ge=1, description="most grid points (trajectories) per job")
    max_result_bytes: int = Field(4 * 2**30, ge=1, description="largest result dataset of one job, in bytes")
    max_queued_jobs: int = Field(100, ge=1, description="most jobs accepted or running at once")
    max_request_bytes: int = Field(1_000_000, ge=1, description="largest request body, in bytes")
    sync_max_point_periods: int = Field(100_000, ge=0, description=(
        "largest job answered synchronously (POST .../execution with 'Prefer: wait=N'), in point-periods: the "
        "points its plan computes times the most forcing periods one may be integrated for (worker/work_estimate.py); "
        "larger jobs, and kinds with no such bound, are answered 201 at once; 0: none is"))
    sync_max_wait: int = Field(30, ge=0, le=600, description=(
        "longest a 'Prefer: wait=N' execution request is held for its small job to end, in seconds (N is "
        "capped to it); a job not ended by then is answered 201, asynchronously"))
    chunk_retries: int = Field(2, ge=0, description="times a failing chunk task is retried before its job fails")
    log_level: str = Field("info", description="log level (debug, info, warning, error)")
    storage_options: SecretStr | None = Field(None, description=(
        "fsspec storage options of STORE_ROOT, as a JSON object (for s3://: "
        '{"endpoint_url": "http://127.0.0.1:9000"}, "key", "secret", ...); credentials may instead come '
        "from the standard AWS_* environment variables (AWS_ACCESS_KEY_ID, AWS_SECRET_ACCESS_KEY, "
        "AWS_ENDPOINT_URL), read by s3fs in the service and in every worker"))
    token: SecretStr | None = Field(None, description=(
        "bearer token: when set, every request but GET /health needs 'Authorization: Bearer TOKEN' "
        "(401 otherwise); when not set, keep --host on loopback. With a users file too, it is one more admin "
        "user, named 'admin'"))
    users_file: str | None = Field(None, description=(
        "JSON file of the named users (name, token_hash, admin), written by 'rayduff users add NAME [--admin]'; "
        "when set, every request but GET /health needs one of their tokens, and each job belongs to its "
        "submitter (service/users.py)"))
    max_job_periods: int = Field(2 * 10**10, ge=1, description=(
        "budget of one job: most trajectory-periods (grid points x forcing periods, resolution check "
        "included, service/quotas.py) it may integrate; over it a submission is refused (413 over-budget)"))
    max_user_periods: int = Field(5 * 10**10, ge=1, description=(
        "quota of one user: most trajectory-periods of their jobs accepted or running together; over it a "
        "submission is refused (429 over-quota, Retry-After)"))
    submit_rate: int = Field(120, ge=1, description=(
        "submissions (POST /processes/*/execution) one user (one address with the single token) may make per "
        "minute, in bursts of up to submit_burst; more are answered 429 rate-limited with Retry-After. A "
        "server without a token or users (one person's, on loopback) has no rate limit"))
    submit_burst: int = Field(30, ge=1, description="submissions one client may make at once before submit_rate applies")
    session_ttl: int = Field(8 * 3600, ge=60, le=30 * 86400, description=(
        "seconds a web sign-in (POST /sign-in) lasts: the session cookie's Max-Age and its expiry in the server"))
    job_visibility: str = Field("private", description=(
        "who reads a job: 'private' (its owner, admins, and everyone once its owner shares it: PUT "
        "/jobs/{id}/sharing) or 'lab' (every signed-in user reads every job; only its owner or an admin "
        "dismisses it)"))

    root_path: str = Field("", description=(
        "the path prefix the service is published under behind a reverse proxy (/rayduff), which the "
        "proxy strips (nginx: location /rayduff/ { proxy_pass http://API/; }); links and Location "
        "headers carry it"))
    forwarded_allow_ips: str = Field("127.0.0.1,::1", description=(
        "comma-separated addresses or networks of the reverse proxies whose X-Forwarded-Proto and "
        "X-Forwarded-For are believed (uvicorn's proxy headers); * for any"))
    trusted_hosts: str | None = Field(None, description=(
        "comma-separated host names the service answers to (*.example.org for any subdomain); a "
        "request with another Host header is refused (400); not set: any"))
    input_references: str = Field("off", description=(
        "on: execute requests may give an input by reference ({\"href\": URL}), fetched by the API from a "
        "host of REFERENCE_HOSTS; off (the default): a reference is refused"))
    reference_hosts: str | None = Field(None, description=(
        "comma-separated host names (or IP literals) that input references may name, matched exactly; "
        "with references on and none listed, every reference is refused"))
    reference_networks: str | None = Field(None, description=(
        "comma-separated addresses or networks (CIDR) a reference's host may resolve to although they "
        "are loopback, private, link-local, multicast or reserved (refused otherwise)"))
    reference_timeout: int = Field(10, ge=1, le=300, description=(
        "seconds a reference's fetch may take in total: resolving, connecting and reading together"))

    @field_validator("cluster")
    @classmethod
    def _cluster(cls, value: str) -> str:
        value = value.strip()
        if value.lower() in CLUSTER_KINDS:
            return value.lower()
        if "://" not in value and ":" not in value:
            raise ValueError(f"must be one of {', '.join(CLUSTER_KINDS)} or a scheduler address "
                             f"(tcp://HOST:PORT), got {value!r}")
        return value

    @field_validator("scheduler", "cluster")
    @classmethod
    def _tls_configured(cls, value: str | None) -> str | None:
        missing = missing_client_tls(value or "")
        if missing:
            raise ValueError(f"a tls:// scheduler needs dask's TLS configuration (the cluster's CA and this "
                             f"client's certificate: a path or the PEM text), not set: {', '.join(missing)}")
        return value

    @field_validator("worker_lifetime", "worker_lifetime_stagger")
    @classmethod
    def _duration(cls, value: str | None) -> str | None:
        if value is not None:
            try:
                parse_timedelta(value)
            except (ValueError, KeyError, TypeError):
                raise ValueError(f"must be a duration such as 55m, 1h or 30s, got {value!r}") from None
        return value

    @model_validator(mode="after")
    def _together(self) -> "Settings":
        if self.scheduler and self.cluster != "local" and self.cluster != self.scheduler:
            raise ValueError(f"scheduler {self.scheduler!r} and cluster {self.cluster!r} disagree: give one of them")
        if self.adapt_minimum is not None and self.adapt_maximum is None:
            raise ValueError("adapt_minimum needs adapt_maximum")
        if self.adapt_maximum is not None and (self.adapt_minimum or 0) > self.adapt_maximum:
            raise ValueError(f"adapt_minimum {self.adapt_minimum} is above adapt_maximum {self.adapt_maximum}")
        if self.adapt_maximum is not None and self.cluster_address:
            raise ValueError("adapt_minimum/adapt_maximum: a cluster at a scheduler address is scaled by "
                             "whoever starts its workers, not by the service")
        return self

    @field_validator("root_path")
    @classmethod
    def _prefix(cls, value: str) -> str:
        value = value.strip().rstrip("/")
        if value and (not value.startswith("/") or any(c in value for c in "?# ")):
            raise ValueError(f"must be a path starting with /, without query or spaces, got {value!r}")
        return value

    @field_validator("trusted_hosts")
    @classmethod
    def _host_patterns(cls, value: str | None) -> str | None:
        for host in _items(value):
            if "*" in host[1:] or (host.startswith("*") and host != "*" and not host.startswith("*.")) \
                    or any(c in host for c in "/@ :"):
                raise ValueError(f"must be host names or *.domain patterns, without scheme or port, got {host!r}")
        return value

    @field_validator("input_references")
    @classmethod
    def _on_off(cls, value: str) -> str:
        if value.strip().lower() not in ("on", "off"):
            raise ValueError("must be on or off")
        return value.strip().lower()

    @field_validator("reference_hosts")
    @classmethod
    def _host_names(cls, value: str | None) -> str | None:
        for host in _items(value):
            if any(c in host for c in "/@ ") or host.count(":") == 1:
                raise ValueError(f"must be host names without scheme, port or path, got {host!r}")
        return value

    @field_validator("forwarded_allow_ips", "reference_networks")
    @classmethod
    def _networks(cls, value: str | None, info: ValidationInfo) -> str | None:
        star = info.field_name == "forwarded_allow_ips"  # uvicorn's "*": any proxy
        for item in _items(value):
            if star and item == "*":
                continue
            try:
                ipaddress.ip_network(item, strict=False)
            except ValueError:
                raise ValueError(f"must be IP addresses or networks (CIDR){', or *' if star else ''}, "
                                 f"got {item!r}") from None
        return value

    @field_validator("storage_options")
    @classmethod
    def _json_object(cls, value: SecretStr | None) -> SecretStr | None:
        if value is not None:
            try:
                opts = json.loads(value.get_secret_value())
            except ValueError as exc:
                raise ValueError(f"not JSON: {exc}") from None
            if not isinstance(opts, dict):
                raise ValueError("must be a JSON object")
        return value

    @field_validator("token")
    @classmethod
    def _token_rule(cls, value: SecretStr | None) -> SecretStr | None:
        secret = value.get_secret_value() if value is not None else None
        if secret is not None and (len(secret) < 8 or any(c.isspace() for c in secret)):
            raise ValueError("must be at least 8 characters, without spaces")
        return value

    @field_validator("users_file")
    @classmethod
    def _users_file_loads(cls, value: str | None) -> str | None:
        if value is not None:
            load_users(value)  # its UsersFileError (a ValueError) says what is wrong, never a hash
        return value

    @field_validator("job_visibility")
    @classmethod
    def _visibility(cls, value: str) -> str:
        if value not in VISIBILITIES:
            raise ValueError(f"must be one of {', '.join(VISIBILITIES)}")
        return value

    @classmethod
    def settings_customise_sources(cls, settings_cls, init_settings, env_settings, dotenv_settings,
                                   file_secret_settings):
        # Settings(...) takes its values as given, as the dataclass before it did: the
        # environment is read by from_env alone, so a test's mapping is the whole environment
        return (init_settings,)

    # ------------------------------------------------------------------ derived
    @property
    def cluster_address(self) -> str | None:
        """The scheduler address the service connects to (``--cluster ADDRESS`` or its alias
        ``--scheduler``); None where the service starts its cluster itself."""
        if self.scheduler:
            return self.scheduler
        return None if self.cluster in CLUSTER_KINDS else self.cluster

    @property
    def ledger_path(self) -> Path:
        return Path(self.data_dir) / "ledger.sqlite"

    @property
    def storage_options_dict(self) -> dict[str, Any]:
        """:attr:`storage_options` parsed (``{}`` when not set)."""
        return dict(json.loads(self.storage_options.get_secret_value())) if self.storage_options else {}

    @property
    def trusted_host_list(self) -> list[str] | None:
        """:attr:`trusted_hosts` as a list (None: any host)."""
        return _items(self.trusted_hosts) or None

    @property
    def forwarded_allow_list(self) -> list[str]:
        """:attr:`forwarded_allow_ips` as a list (what uvicorn takes)."""
        return _items(self.forwarded_allow_ips)

    @property
    def reference_host_set(self) -> frozenset[str]:
        """:attr:`reference_hosts` as lower-case names (a trailing dot dropped)."""
        return frozenset(h.lower().strip("[]").rstrip(".") for h in _items(self.reference_hosts))

    @property
    def reference_network_list(self) -> tuple[ipaddress.IPv4Network | ipaddress.IPv6Network, ...]:
        """:attr:`reference_networks` parsed."""
        return tuple(ipaddress.ip_network(n, strict=False) for n in _items(self.reference_networks))

    @property
    def stores(self) -> str:
        """The data root for job stores (path or URL)."""
        if self.store_root:
            return self.store_root
        return str(Path(self.data_dir).resolve() / "jobs")

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_env(cls, environ: Mapping[str, str] | None = None, **overrides: Any) -> "Settings":
        """The settings of ``environ`` (default ``os.environ``) with ``overrides`` (flags) over them."""
        from_environment = _Environment(cls, os.environ if environ is None else environ)()
        return cls._build(from_environment, _given(cls, overrides), from_environment)

    def with_overrides(self, **overrides: Any) -> "Settings":
        current = {name: getattr(self, name) for name in type(self).model_fields}
        return self._build(current, _given(type(self), overrides), {})

    @classmethod
    def _build(cls, base: dict[str, Any], given: dict[str, Any], from_environment: Mapping[str, str]) -> "Settings":
        values = {**base, **given}
        try:
            return cls(**values)
        except ValidationError as exc:
            env_raw = {k: v for k, v in from_environment.items() if k not in given}
            raise SettingsError(_problems(cls, exc, env_raw)) from None

    @classmethod
    def describe(cls) -> dict[str, dict[str, Any]]:
        """Name → {env, help, default, type}: what the CLI builds its flags from."""
        return {name: {"env": ENV_PREFIX + name.upper(), "help": info.description, "default": info.default,
                       "type": _flag_type(info)}
                for name, info in cls.model_fields.items()}


class _Environment(EnvSettingsSource):
    """The library's reading of ``RAYDUFF_*`` variables, from a given mapping instead of
    ``os.environ`` (the hook its own dotenv source overrides)."""

    def __init__(self, settings_cls: type[BaseSettings], environ: Mapping[str, str]):
        self._environ = environ
        super().__init__(settings_cls)

    def _load_env_vars(self) -> Mapping[str, str | None]:
        return parse_env_vars(self._environ, self.case_sensitive, self.env_ignore_empty, self.env_parse_none_str)


def _items(value: str | None) -> list[str]:
    """The members of a comma-separated setting (blank ones dropped)."""
    return [item.strip() for item in (value or "").split(",") if item.strip()]


def _given(cls: type[Settings], overrides: Mapping[str, Any]) -> dict[str, Any]:
    given = {k: v for k, v in overrides.items() if v is not None}
    unknown = set(given) - set(cls.model_fields)
    if unknown:
        raise TypeError(f"unknown settings: {', '.join(sorted(unknown))}")
    return given


def _flag_type(info: FieldInfo) -> type:
    """``int`` for an integer setting, else ``str`` (a secret is given as its text)."""
    types = [t for t in get_args(info.annotation) if t is not type(None)] or [info.annotation]
    return int if types[0] is int else str


def _problems(cls: type[Settings], exc: ValidationError, env_raw: Mapping[str, str]) -> list[tuple[str, str]]:
    """One ``(name, reason)`` per bad setting. A value read from the environment that is not of
    the setting's type at all is named by its variable (``RAYDUFF_WORKERS: must be an
    integer``): that text is the user's; a rule broken names the setting (``workers: must be >= 1``)."""
    out: dict[str, str] = {}
    seen: set[str] = set()
    for err in exc.errors():
        if not err["loc"]:  # a rule across settings (_together): its message names them
            out["settings"] = str(err["ctx"]["error"])
            continue
        name = str(err["loc"][0])
        if name in seen:  # one reason a setting: pydantic may list several for a union
            continue
        seen.add(name)
        info = cls.model_fields[name]
        kind = err["type"]
        if kind == "value_error":
            out[name] = str(err["ctx"]["error"])
        elif kind in ("greater_than_equal", "less_than_equal"):
            out[name] = _bounds(info)
        else:  # not of the setting's type
            secret = SecretStr in get_args(info.annotation)
            wanted = "an integer" if _flag_type(info) is int else "a string"
            raw = env_raw.get(name, err.get("input"))
            shown = "" if secret else f", got {raw!r}"
            out[ENV_PREFIX + name.upper() if name in env_raw else name] = f"must be {wanted}{shown}"
    return list(out.items())


def _bounds(info: FieldInfo) -> str:
    lo = next((m.ge for m in info.metadata if isinstance(m, Ge)), None)
    hi = next((m.le for m in info.metadata if isinstance(m, Le)), None)
    if lo is not None and hi is not None:
        return f"must be in {lo}..{hi}"
    return f"must be >= {lo}" if lo is not None else f"must be <= {hi}"
