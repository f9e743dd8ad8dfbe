"""File storage: a local working folder, optionally mirrored to an S3-compatible object store.

Keys are relative paths (``coaches/<coach>/trials/<id>/video.mp4``). The video decoders, the
reference folders and the drawn videos work on files, so every key is used through its local
path (:meth:`Storage.path`). On one machine that folder is the storage itself (the embedded
default). When API processes and workers run on several machines, an object store
(:class:`S3Store`, selected by ``COACH_STORAGE_BACKEND=s3``) holds the data they share and the
local folder becomes each machine's working copy:

- what is written through :meth:`Storage.write_stream` is sent to the store as it is written;
  files written in place (a reference's folder, a trial's plots and videos, a resumable
  upload's bytes) are sent by :meth:`Storage.publish` once complete;
- :meth:`Storage.path` brings a key (one object, or every object under ``key/``) from the store
  when the local copy is missing or older than the stored one;
- :meth:`Storage.delete` removes a key from both.
"""

from __future__ import annotations

import json
import logging
import os
import shutil
import time
import uuid
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol

if TYPE_CHECKING:
    from .settings import Settings


log = logging.getLogger("virtual_coach.storage")


class StorageError(Exception):
    """A write refused: more bytes than its limit, or a key outside the storage."""


class StorageUnavailable(Exception):
    """The object store does not answer (or refuses the service's credentials)."""


@dataclass(frozen=True)
class Stored:
    """An object in the store: its size in bytes, when it was last written (epoch s) and its
    entity tag (which changes whenever it is written)."""

    size: int
    modified: float
    etag: str = ""


class ObjectStore(Protocol):
    """What :class:`Storage` needs of an object store."""

    def put(self, key: str, source: Path) -> Stored: ...
    def get(self, key: str, target: Path) -> bool: ...
    def under(self, key: str) -> dict[str, Stored]: ...
    def remove(self, keys: Iterable[str]) -> None: ...
    def check(self) -> str | None: ...


class Storage:
    """Keys as files under ``root``, mirrored to ``remote`` when one is given."""

    def __init__(self, root: str | os.PathLike[str], remote: ObjectStore | None = None) -> None:
        self.root = Path(root).resolve()
        self.root.mkdir(parents=True, exist_ok=True)
        self.remote = remote

    def local(self, key: str) -> Path:
        """Where ``key`` lies in the local folder, as it is (nothing fetched)."""
        target = (self.root / key).resolve()
        if self.root not in target.parents and target != self.root:
            raise StorageError(f"key {key!r} escapes the storage root")
        return target

    def path(self, key: str) -> Path:
        """The local file (or folder) of ``key``, brought up to date from the object store.

        A local copy is replaced when the store holds another version than the one it was
        last sent or fetched as (its entity tag), unless it has been written here since and not
        sent yet (a resumable upload's bytes being appended); one the store no longer holds
        (deleted on another machine) is removed, unless it was never sent."""
        target = self.local(key)
        if self.remote is None:
            return target
        stored = self.remote.under(key)
        for name, held in stored.items():
            copy = self.local(name)
            synced = self._synced(name)
            if copy.exists() and synced is not None:
                if synced["etag"] == held.etag or not _unchanged(copy, synced):
                    continue
            elif copy.exists():
                continue  # written here and not sent yet
            copy.parent.mkdir(parents=True, exist_ok=True)
            partial = copy.with_name(f".{copy.name}.{uuid.uuid4().hex}.part")
            try:
                if self.remote.get(name, partial):
                    partial.replace(copy)
                    self._record(name, copy, held.etag)
            finally:
                partial.unlink(missing_ok=True)
        removed = False
        for copy in [target] if target.is_file() else target.rglob("*") if target.is_dir() else []:
            name = str(copy.relative_to(self.root))
            if copy.is_file() and name not in stored and self._synced(name) is not None:
                copy.unlink(missing_ok=True)
                self._forget(name)
                removed = True
        if removed and target.is_dir() and not any(p.is_file() for p in target.rglob("*")):
            shutil.rmtree(target, ignore_errors=True)  # the whole folder was deleted elsewhere
        return target

    def publish(self, key: str) -> None:
        """Send the local file of ``key``, or every file under its folder written since it was
        last sent or fetched, to the object store (nothing to do without one)."""
        if self.remote is None:
            return
        target = self.local(key)
        if target.is_file():
            files = [target]
        else:
            files = sorted(p for p in target.rglob("*") if p.is_file())
        for path in files:
            name = str(path.relative_to(self.root))
            if path.name.startswith(".") and path.name.endswith(".part"):
                continue
            synced = self._synced(name)
            if synced is not None and _unchanged(path, synced):
                continue  # sent (or fetched) before, and not written since
            stored = self.remote.put(name, path)
            self._record(name, path, stored.etag)

    def _record_path(self, name: str) -> Path:
        return self.root / SYNC / f"{name}.json"

    def _synced(self, name: str) -> dict[str, Any] | None:
        """What the local copy of ``name`` was when last sent or fetched, if it ever was."""
        try:
            record: dict[str, Any] = json.loads(self._record_path(name).read_text())
        except (FileNotFoundError, ValueError):
            return None
        return record

    def _record(self, name: str, copy: Path, etag: str) -> None:
        status = copy.stat()
        record = self._record_path(name)
        record.parent.mkdir(parents=True, exist_ok=True)
        partial = record.with_name(f".{record.name}.{uuid.uuid4().hex}.part")
        partial.write_text(
            json.dumps({"etag": etag, "size": status.st_size, "mtime_ns": status.st_mtime_ns})
        )
        partial.replace(record)

    def _forget(self, key: str) -> None:
        record = self._record_path(key)
        record.unlink(missing_ok=True)
        shutil.rmtree(self.root / SYNC / key, ignore_errors=True)

    def write_stream(
        self,
        key: str,
        chunks: Iterable[bytes],
        limit: int | None = None,
        verify: Callable[[Path], None] | None = None,
    ) -> int:
        """Write ``chunks`` to ``key`` atomically (temporary file, fsync, rename), and to the
        object store; returns the bytes written.

        Raises StorageError (leaving nothing behind) when more than ``limit`` bytes arrive.
        ``verify`` is called with the temporary file once it is complete: what it raises
        leaves nothing behind either, and nothing is ever at ``key`` meanwhile.
        """
        target = self.local(key)
        target.parent.mkdir(parents=True, exist_ok=True)
        temporary = target.with_name(f".{target.name}.{uuid.uuid4().hex}.part")
        size = 0
        try:
            with temporary.open("wb") as handle:
                for chunk in chunks:
                    size += len(chunk)
                    if limit is not None and size > limit:
                        raise StorageError(f"more than {limit} bytes")
                    handle.write(chunk)
                handle.flush()
                os.fsync(handle.fileno())
            if verify is not None:
                verify(temporary)
            temporary.replace(target)
        except BaseException:
            temporary.unlink(missing_ok=True)
            raise
        self.publish(key)
        return size

    def exists(self, key: str) -> bool:
        return self.path(key).exists()

    def delete(self, key: str) -> None:
        """Remove ``key`` (a file, or a folder and all under it) here and in the object store."""
        target = self.local(key)
        if target.is_dir():
            shutil.rmtree(target, ignore_errors=True)
        else:
            target.unlink(missing_ok=True)
        if self.remote is not None:
            self._forget(key)
            self.remote.remove(self.remote.under(key))

    def files(self) -> dict[str, float]:
        """Every stored key with the time it was last written: the local folder's files and,
        with an object store, its objects (cut-off ``.part`` files included)."""
        found: dict[str, float] = {}
        for path in self.root.rglob("*"):
            try:
                if path.is_file() and path.relative_to(self.root).parts[0] != SYNC:
                    found[str(path.relative_to(self.root))] = path.stat().st_mtime
            except FileNotFoundError:  # renamed or removed meanwhile
                continue
        if self.remote is not None:
            for key, stored in self.remote.under("").items():
                found[key] = max(found.get(key, 0.0), stored.modified)
        return found

    def check(self) -> str | None:
        """What keeps storage from being written, or None."""
        probe = self.root / f".ready-{uuid.uuid4().hex}"
        try:
            self.root.mkdir(parents=True, exist_ok=True)
            probe.write_bytes(b"")
            probe.unlink()
        except OSError as error:
            return f"storage is not writable: {error.strerror}"
        return None if self.remote is None else self.remote.check()


#: Folder under the storage root where each local copy's last exchange with the object store
#: is recorded (entity tag, size and time of the local file then).
SYNC = ".sync"


def _unchanged(copy: Path, synced: dict[str, Any]) -> bool:
    """Whether ``copy`` is as it was when last sent or fetched."""
    try:
        status = copy.stat()
    except FileNotFoundError:
        return False
    return bool(status.st_size == synced["size"] and status.st_mtime_ns == synced["mtime_ns"])


class S3Store:
    """One bucket of an S3-compatible object store (AWS S3, SeaweedFS, MinIO, Ceph), through
    boto3. The bucket is created on first use if it does not exist."""

    def __init__(
        self,
        bucket: str,
        *,
        endpoint_url: str | None = None,
        access_key_id: str | None = None,
        secret_access_key: str | None = None,
        region: str = "us-east-1",
        timeout_s: float = 10.0,
    ) -> None:
        try:
            import boto3
            from botocore.config import Config
        except ImportError as error:  # pragma: no cover - depends on the install
            raise StorageUnavailable(
                "COACH_STORAGE_BACKEND=s3 needs boto3: pip install 'virtual-coach[s3]'"
            ) from error
        self.bucket = bucket
        self.client: Any = boto3.client(
            "s3",
            endpoint_url=endpoint_url,
            aws_access_key_id=access_key_id,
            aws_secret_access_key=secret_access_key,
            region_name=region,
            config=Config(
                s3={"addressing_style": "path"},
                connect_timeout=timeout_s,
                read_timeout=timeout_s,
                retries={"max_attempts": 3, "mode": "standard"},
            ),
        )
        self._bucket_ready = False

    def _call(self, method: str, **arguments: Any) -> Any:
        from botocore.exceptions import BotoCoreError, ClientError

        if not self._bucket_ready and method != "head_bucket":
            self._ensure_bucket()
        try:
            return getattr(self.client, method)(**arguments)
        except ClientError as error:
            code = error.response.get("Error", {}).get("Code", "")
            if code in ("NoSuchKey", "404") and method in ("get_object", "head_object"):
                raise FileNotFoundError(arguments.get("Key")) from error
            log.error("object store: %s refused: %s", method, error)
            raise StorageUnavailable(f"the object store refused {method} ({code})") from error
        except BotoCoreError as error:
            log.error("object store: %s: %s", method, error)
            raise StorageUnavailable(
                f"the object store does not answer ({type(error).__name__})"
            ) from error

    def _ensure_bucket(self) -> None:
        from botocore.exceptions import BotoCoreError, ClientError

        try:
            self.client.head_bucket(Bucket=self.bucket)
        except ClientError as error:
            if error.response.get("Error", {}).get("Code") not in ("404", "NoSuchBucket"):
                code = error.response.get("Error", {}).get("Code", "")
                log.error("object store: the bucket: %s", error)
                raise StorageUnavailable(f"the object store refused the bucket ({code})") from error
            try:
                self.client.create_bucket(Bucket=self.bucket)
            except ClientError as created:
                code = created.response.get("Error", {}).get("Code", "")
                if code not in ("BucketAlreadyOwnedByYou", "BucketAlreadyExists"):
                    raise StorageUnavailable(
                        f"the object store refused to create the bucket ({code})"
                    ) from created
        except BotoCoreError as error:
            log.error("object store: the bucket: %s", error)
            raise StorageUnavailable(
                f"the object store does not answer ({type(error).__name__})"
            ) from error
        self._bucket_ready = True

    def put(self, key: str, source: Path) -> Stored:
        size = source.stat().st_size
        with source.open("rb") as handle:
            answer = self._call("put_object", Bucket=self.bucket, Key=key, Body=handle)
        return Stored(size, time.time(), str(answer.get("ETag", "")))

    def get(self, key: str, target: Path) -> bool:
        """``key`` written to ``target``; False if the store no longer holds it."""
        from botocore.exceptions import BotoCoreError

        try:
            answer = self._call("get_object", Bucket=self.bucket, Key=key)
        except FileNotFoundError:
            return False
        try:
            with target.open("wb") as handle:
                for chunk in answer["Body"].iter_chunks(1024 * 1024):
                    handle.write(chunk)
        except BotoCoreError as error:  # the connection lost while reading
            log.error("object store: reading %s: %s", key, error)
            raise StorageUnavailable(
                f"the object store does not answer ({type(error).__name__})"
            ) from error
        return True

    def under(self, key: str) -> dict[str, Stored]:
        """The object ``key`` and every object under ``key/`` (every object for ``""``)."""
        found: dict[str, Stored] = {}
        prefix = "" if not key else key.rstrip("/")
        token: str | None = None
        while True:
            arguments: dict[str, Any] = {"Bucket": self.bucket, "Prefix": prefix}
            if token:
                arguments["ContinuationToken"] = token
            page = self._call("list_objects_v2", **arguments)
            for item in page.get("Contents", []):
                name = item["Key"]
                if not prefix or name == prefix or name.startswith(prefix + "/"):
                    found[name] = Stored(
                        int(item["Size"]), item["LastModified"].timestamp(),
                        str(item.get("ETag", "")),
                    )  # fmt: skip
            token = page.get("NextContinuationToken")
            if not page.get("IsTruncated") or not token:
                return found

    def remove(self, keys: Iterable[str]) -> None:
        names = list(keys)
        for start in range(0, len(names), 1000):
            batch = [{"Key": name} for name in names[start : start + 1000]]
            answer = self._call("delete_objects", Bucket=self.bucket, Delete={"Objects": batch})
            if answer.get("Errors"):
                first = answer["Errors"][0]
                raise StorageUnavailable(
                    f"the object store kept {len(answer['Errors'])} of the objects to delete "
                    f"({first.get('Code', '')})"
                )

    def check(self) -> str | None:
        try:
            self._ensure_bucket()
            self._call("list_objects_v2", Bucket=self.bucket, MaxKeys=1)
        except StorageUnavailable as error:
            return str(error)
        return None


def open_storage(settings: Settings) -> Storage:
    """The storage the settings select: the local folder alone, or mirrored to S3."""
    if settings.storage_backend == "s3":
        remote = S3Store(
            settings.s3_bucket,
            endpoint_url=settings.s3_endpoint_url,
            access_key_id=settings.s3_access_key_id,
            secret_access_key=(
                None
                if settings.s3_secret_access_key is None
                else settings.s3_secret_access_key.get_secret_value()
            ),
            region=settings.s3_region,
        )
        return Storage(settings.storage_dir, remote)
    return Storage(settings.storage_dir)


def owned_folder(coach_id: object, kind: str, row_id: object) -> str:
    """The storage key of a coach's row's folder: ``coaches/<coach>/<kind>/<id>`` (kind:
    trials, references or sessions)."""
    return f"coaches/{coach_id}/{kind}/{row_id}"
